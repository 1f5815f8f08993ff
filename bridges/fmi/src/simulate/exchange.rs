//! A model-exchange run with FMPy's algorithm (`simulateME` of FMPy
//! 0.3.32): the initial event iteration, output points `t₀ + n·Δ`, each
//! step cut at the next time event and input event, `completedIntegratorStep`
//! where the FMU needs it, event mode on a time, state, step or input
//! event, and a row recorded at every step end and before every event
//! (FMPy's `record_events=True`).

use super::solver::{Adaptive, Euler, Integrate, Solver};
use super::{
    Options, SimResult, apply_inputs, exchange_interval, initialise, isclose, prepare, sample,
};
use crate::{Error, Fmu, Instance, Result};

/// Runs the event iteration (`newDiscreteStates` / `updateDiscreteStates`
/// until the FMU needs no more): the next time event, or `Err(None)` if the
/// FMU asked to end the run.
fn event_iteration(inst: &mut Instance) -> Result<Result<Option<f64>, ()>> {
    loop {
        let u = inst.update_discrete_states()?;
        if u.terminate {
            return Ok(Err(()));
        }
        if !u.again {
            return Ok(Ok(u.next_event_time));
        }
    }
}

/// Event mode at the current time: enter it, run `in_event_mode` (inputs
/// after an input event), iterate, back to continuous time, and restart
/// the solver. The next time event, or `Err(())` if the FMU asked to end
/// the run.
fn handle_event(
    inst: &mut Instance,
    solver: &mut dyn Integrate,
    in_event_mode: impl FnOnce(&mut Instance) -> Result<()>,
) -> Result<Result<Option<f64>, ()>> {
    inst.enter_event_mode()?;
    in_event_mode(inst)?;
    let next = event_iteration(inst)?;
    if next.is_ok() {
        inst.enter_continuous_time_mode()?;
        solver.reset(inst, 0.0)?;
    }
    Ok(next)
}

/// A model-exchange instance integrated in continuous time between the
/// points a caller chooses (a workspace's communication steps), with its
/// events handled on the way: what makes an ME FMU usable where a
/// co-simulation one is.
pub(crate) struct Continuous {
    solver: Box<dyn Integrate + Send>,
    next_event: Option<f64>,
    needs_completed_step: bool,
    /// Events handled so far.
    pub(crate) events: u64,
}

impl std::fmt::Debug for Continuous {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Continuous")
            .field("next_event", &self.next_event)
            .field("events", &self.events)
            .finish_non_exhaustive()
    }
}

impl Continuous {
    /// After initialisation: the initial event iteration, continuous-time
    /// mode, and the solver (`max_step` bounds the adaptive one's steps).
    ///
    /// # Errors
    /// The FMU's status, or a model that ends its run at once.
    pub(crate) fn start(
        inst: &mut Instance,
        me: &crate::model::ModelExchange,
        solver: Solver,
        rtol: f64,
        max_step: f64,
    ) -> Result<Self> {
        let Ok(next_event) = event_iteration(inst)? else {
            return Err(Error::Value(format!(
                "{}: the model asked to end the run during its initial event iteration",
                inst.name()
            )));
        };
        inst.enter_continuous_time_mode()?;
        let (nx, nz) = (me.states.len(), me.event_indicators);
        let solver: Box<dyn Integrate + Send> = match solver {
            Solver::Euler => Box::new(Euler::new(inst, nx, nz)?),
            Solver::Adaptive => Box::new(Adaptive::new(inst, nx, nz, rtol, max_step)?),
        };
        Ok(Self {
            solver,
            next_event,
            needs_completed_step: me.needs_completed_integrator_step,
            events: 0,
        })
    }

    /// Integrates from `t` to `t_end`, stopping at each time and state
    /// event to handle it. `Some(t)` if the model ended its run at `t`.
    ///
    /// # Errors
    /// The FMU's status or the solver's failure.
    pub(crate) fn advance(
        &mut self,
        inst: &mut Instance,
        t: f64,
        t_end: f64,
    ) -> Result<Option<f64>> {
        let mut time = t;
        while time < t_end && !isclose(time, t_end) {
            let mut next = t_end;
            if let Some(te) = self.next_event
                && next > te
                && !isclose(next, te)
            {
                next = te;
            }
            let time_event = self.next_event.is_some_and(|te| isclose(next, te));
            let (state_event, reached) = self.solver.step(inst, time, next)?;
            time = reached;
            inst.set_time(time)?;
            let step_event = if self.needs_completed_step {
                let (event, terminate) = inst.completed_integrator_step()?;
                if terminate {
                    return Ok(Some(time));
                }
                event
            } else {
                false
            };
            if time_event || state_event || step_event {
                self.events += 1;
                match handle_event(inst, self.solver.as_mut(), |_| Ok(()))? {
                    Ok(next) => self.next_event = next,
                    Err(()) => return Ok(Some(time)),
                }
            }
        }
        Ok(None)
    }
}

/// Runs `fmu`, loaded for model exchange, with `opts` (see
/// [`super::simulate`]).
pub(super) fn simulate(
    fmu: &Fmu,
    opts: &Options,
    progress: &mut dyn FnMut(f64),
) -> Result<SimResult> {
    let md = &fmu.model;
    let me = md
        .model_exchange
        .as_ref()
        .ok_or_else(|| Error::NoSuchInterface {
            model: md.model_name.clone(),
            interface: "model exchange",
        })?;
    let p = prepare(fmu, opts, exchange_interval)?;
    let (start, stop, interval) = (p.start, p.stop, p.step);
    let rtol = opts
        .tolerance
        .or(md.default_experiment.tolerance)
        .unwrap_or(1e-5);
    if !(rtol.is_finite() && rtol > 0.0) {
        return Err(Error::Value(format!(
            "tolerance {rtol}: must be a positive number"
        )));
    }
    let (nx, nz) = (me.states.len(), me.event_indicators);
    let mut inst = fmu.instantiate(&md.model_name)?;
    initialise(&mut inst, opts, &p, false)?;
    let Ok(mut next_event_time) = event_iteration(&mut inst)? else {
        return Err(Error::Value(format!(
            "{}: the model asked to end the run during its initial event iteration",
            md.model_name
        )));
    };
    inst.enter_continuous_time_mode()?;
    let mut solver: Box<dyn Integrate> = match opts.solver {
        Solver::Euler => Box::new(Euler::new(&mut inst, nx, nz)?),
        Solver::Adaptive => Box::new(Adaptive::new(
            &mut inst,
            nx,
            nz,
            rtol,
            (stop - start) / 50.0,
        )?),
    };
    let mut out = SimResult {
        names: p.record.iter().map(|v| v.name.clone()).collect(),
        types: p.record.iter().map(|v| v.ty).collect(),
        rows: Vec::new(),
        terminated_at: None,
        error: None,
        steps: 0,
        solver_steps: None,
    };
    let mut time = start;
    let mut n: u64 = 0;
    let mut next_report = 0.1;
    let result = (|| -> Result<()> {
        loop {
            out.rows.push(sample(&mut inst, &p.record, time)?);
            if time > stop || isclose(time, stop) {
                return Ok(());
            }
            #[allow(
                clippy::cast_precision_loss,
                reason = "step counts stay far below 2^52"
            )]
            let next_regular = start + (n + 1) as f64 * interval;
            let mut next = next_regular;
            let input_time = p.next_event(time);
            if next > input_time && !isclose(next, input_time) {
                next = input_time;
            }
            if let Some(te) = next_event_time
                && next > te
                && !isclose(next, te)
            {
                next = te;
            }
            if next > stop && !isclose(next, stop) {
                next = stop;
            }
            let input_event = isclose(next, input_time);
            let time_event = next_event_time.is_some_and(|te| isclose(next, te));
            let (state_event, reached) = solver.step(&mut inst, time, next)?;
            out.steps += 1;
            time = reached;
            inst.set_time(time)?;
            apply_inputs(&mut inst, opts, &p, time, (true, false, false))?;
            if isclose(time, next_regular) {
                n += 1;
            }
            let step_event = if me.needs_completed_integrator_step {
                let (event, terminate) = inst.completed_integrator_step()?;
                if terminate {
                    out.terminated_at = Some(time);
                    return Ok(());
                }
                event
            } else {
                false
            };
            if input_event || time_event || state_event || step_event {
                out.rows.push(sample(&mut inst, &p.record, time)?);
                // The inputs after an input event are set in event mode.
                let inputs = |inst: &mut Instance| {
                    if input_event {
                        apply_inputs(inst, opts, &p, time, (true, true, true))
                    } else {
                        Ok(())
                    }
                };
                match handle_event(&mut inst, solver.as_mut(), inputs)? {
                    Ok(next) => next_event_time = next,
                    Err(()) => {
                        out.terminated_at = Some(time);
                        return Ok(());
                    }
                }
            }
            let done = if stop > start {
                (time - start) / (stop - start)
            } else {
                1.0
            };
            if done >= next_report {
                progress(done.min(1.0));
                next_report += 0.1;
            }
        }
    })();
    out.solver_steps = solver.counts();
    if let Err(e) = result {
        out.error = Some(e.to_string());
    } else if let Some(t) = out.terminated_at {
        tracing::info!("{}: the FMU ended its run at t = {t}", md.model_name);
    }
    if out.error.is_none()
        && let Err(e) = inst.terminate()
    {
        out.error = Some(e.to_string());
    }
    Ok(out)
}
