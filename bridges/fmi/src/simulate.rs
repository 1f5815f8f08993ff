//! Co-simulating one FMU on its own (`trocar fmu simulate`), with FMPy's
//! algorithm so that the two tools' results can be diffed: the same start
//! values at the same moments, inputs interpolated the same way, the
//! communication points `t_n = t_0 + n·h` (never accumulated), and a CSV in
//! FMPy's layout (`"time"` and every output; reals, then integers, then
//! Booleans; strings are not recorded).

use std::fmt::Write as _;

use crate::model::{Causality, FmiVersion, Value, VarType, Variability, Variable};
use crate::{Error, Fmu, Result, StepOutcome};

mod defaults;
mod exchange;
mod input;
mod solver;
pub use defaults::{auto_interval, default_interval, exchange_interval};
pub(crate) use exchange::Continuous;
pub use input::InputTable;
pub use solver::Solver;

/// What to simulate.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Start time (default: the default experiment's, else 0).
    pub start: Option<f64>,
    /// Stop time (default: the default experiment's, else start + 1).
    pub stop: Option<f64>,
    /// Communication step (default: the FMU's fixed internal step or the
    /// default experiment's step, doubled until at most 1000 steps).
    pub step: Option<f64>,
    /// Start values by name, as text (parsed by each variable's type).
    pub set: Vec<(String, String)>,
    /// Input signals.
    pub input: Option<InputTable>,
    /// Relative tolerance passed to the FMU (default: none); for model
    /// exchange also the adaptive solver's (default: the default
    /// experiment's, else 1e-5, as FMPy).
    pub tolerance: Option<f64>,
    /// The integrator of a model-exchange run (co-simulation FMUs
    /// integrate themselves).
    pub solver: Solver,
}

/// Python's `math.isclose` with its defaults (relative 1e-9, absolute 0);
/// an infinity is close only to itself.
#[must_use]
pub fn isclose(a: f64, b: f64) -> bool {
    a == b || (a.is_finite() && b.is_finite() && (a - b).abs() <= 1e-9 * a.abs().max(b.abs()))
}

/// A simulation's recorded result.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// The recorded variables (outputs, in FMPy's column order).
    pub names: Vec<String>,
    /// Their types.
    pub types: Vec<VarType>,
    /// Rows: time, then one value per name.
    pub rows: Vec<(f64, Vec<Value>)>,
    /// Why the run ended early, if it did (the FMU terminated, or failed:
    /// then `error` says how).
    pub terminated_at: Option<f64>,
    /// The FMU's failure, if it failed mid-run (the rows are those before).
    pub error: Option<String>,
    /// Steps done (co-simulation: communication steps; model exchange:
    /// solver calls, one per output interval or event).
    pub steps: u64,
    /// Model exchange with the adaptive solver: the steps it took inside
    /// those, and how many of them it rejected and retried.
    pub solver_steps: Option<(u64, u64)>,
}

/// The outputs FMPy records, in its column order for `version`.
fn recorded(fmu: &Fmu) -> Vec<Variable> {
    let outs: Vec<&Variable> = fmu
        .model
        .variables
        .iter()
        .filter(|v| v.causality == Causality::Output && v.name != "time")
        .collect();
    let order: &[VarType] = match fmu.model.fmi_version {
        FmiVersion::V2 => &[VarType::Real, VarType::Integer, VarType::Boolean],
        FmiVersion::V3 => &[
            VarType::Real,
            VarType::Integer,
            VarType::Int64,
            VarType::Boolean,
        ],
    };
    order
        .iter()
        .flat_map(|t| {
            outs.iter()
                .filter(move |v| v.ty == *t)
                .map(|v| (*v).clone())
        })
        .collect()
}

/// What [`prepare`] resolved before anything of the FMU runs.
pub(crate) struct Prepared {
    pub(crate) start: f64,
    pub(crate) stop: f64,
    /// The output interval (co-simulation: the communication step).
    pub(crate) step: f64,
    pub(crate) starts: Vec<(Variable, Value)>,
    /// (column, variable, discrete) of each input the table drives.
    pub(crate) inputs: Vec<(usize, Variable, bool)>,
    pub(crate) record: Vec<Variable>,
    /// FMPy's input events: repeated times, and where a discrete input's
    /// value changes.
    pub(crate) events: Vec<f64>,
}

impl Prepared {
    /// The first input event after `t` (not within `isclose` of it).
    pub(crate) fn next_event(&self, t: f64) -> f64 {
        self.events
            .iter()
            .copied()
            .find(|&e| e > t && !isclose(e, t))
            .unwrap_or(f64::INFINITY)
    }
}

/// Resolves the run's times, start values and inputs; `default_step`
/// gives the interval from the run's length when `opts.step` is `None`.
/// A bad name or value is an error before anything runs.
pub(crate) fn prepare(
    fmu: &Fmu,
    opts: &Options,
    default_step: impl FnOnce(f64) -> f64,
) -> Result<Prepared> {
    let md = &fmu.model;
    let exp = md.default_experiment;
    let start = opts.start.or(exp.start_time).unwrap_or(0.0);
    let stop = opts.stop.or(exp.stop_time).unwrap_or(start + 1.0);
    if !(start.is_finite() && stop.is_finite() && stop >= start) {
        return Err(Error::Value(format!(
            "start {start} and stop {stop}: need finite start ≤ stop"
        )));
    }
    let step = match opts.step {
        Some(h) => h,
        None => default_step(stop - start),
    };
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::Value(format!(
            "step {step}: must be a positive number of seconds"
        )));
    }
    // Resolve everything before instantiating: a bad name changes nothing.
    let mut starts = Vec::new();
    for (name, text) in &opts.set {
        let var = md.require(name)?;
        let value = crate::model::parse_value(var.ty, text)
            .map_err(|e| Error::Value(format!("--set {name}={text}: {e}")))?;
        if var.variability == Variability::Constant {
            return Err(Error::Value(format!(
                "--set {name}: the variable is a constant"
            )));
        }
        if !(var.settable_in_instantiated() || var.settable_in_initialization()) {
            return Err(Error::Value(format!(
                "--set {name}: the variable cannot be set (it is {} {}{}); set parameters or inputs",
                format!("{:?}", var.variability).to_lowercase(),
                format!("{:?}", var.causality).to_lowercase(),
                var.initial
                    .map(|i| format!(", initial {}", format!("{i:?}").to_lowercase()))
                    .unwrap_or_default()
            )));
        }
        starts.push((var.clone(), value));
    }
    let mut inputs = Vec::new();
    if let Some(table) = &opts.input {
        for (j, name) in table.names.iter().enumerate() {
            let Some(var) = md.variable(name) else {
                tracing::warn!(
                    "input column \"{name}\" is not a variable of {}; ignored",
                    md.model_name
                );
                continue;
            };
            if var.causality != Causality::Input && var.variability != Variability::Tunable {
                tracing::warn!(
                    "input column \"{name}\" is not an input of {}; ignored",
                    md.model_name
                );
                continue;
            }
            if matches!(var.ty, VarType::String | VarType::Unsupported(_)) {
                return Err(Error::Value(format!(
                    "input column \"{name}\": variables of type {} cannot be read from a CSV",
                    var.ty.name(md.fmi_version)
                )));
            }
            let discrete = var.ty != VarType::Real
                || matches!(
                    var.variability,
                    Variability::Discrete | Variability::Tunable
                );
            inputs.push((j, var.clone(), discrete));
        }
        for v in md
            .variables
            .iter()
            .filter(|v| v.causality == Causality::Input)
        {
            if !table.names.contains(&v.name) {
                tracing::warn!("missing input for variable \"{}\"", v.name);
            }
        }
    }
    let record = recorded(fmu);
    let mut events: Vec<f64> = Vec::new();
    if let Some(table) = &opts.input {
        for w in table.time.windows(2) {
            if w[1] == w[0] {
                events.push(w[0]);
            }
        }
        for (j, var, _) in &inputs {
            if matches!(
                var.variability,
                Variability::Discrete | Variability::Tunable
            ) {
                let col = &table.columns[*j];
                for i in 1..col.len() {
                    if col[i] != col[i - 1] {
                        events.push(table.time[i]);
                    }
                }
            }
        }
        events.sort_by(f64::total_cmp);
        events.dedup();
    }
    Ok(Prepared {
        start,
        stop,
        step,
        starts,
        inputs,
        record,
        events,
    })
}

/// Sets the inputs at `t` (`continuous`/`discrete` choose which, as
/// FMPy's `Input.apply`).
pub(crate) fn apply_inputs(
    inst: &mut crate::Instance,
    opts: &Options,
    p: &Prepared,
    t: f64,
    (continuous, discrete, after_event): (bool, bool, bool),
) -> Result<()> {
    let Some(table) = &opts.input else {
        return Ok(());
    };
    let version = inst.version();
    for (j, var, is_discrete) in &p.inputs {
        if (*is_discrete && !discrete) || (!*is_discrete && !continuous) {
            continue;
        }
        let x = table.value_at(*j, t, *is_discrete, after_event);
        #[allow(
            clippy::cast_possible_truncation,
            reason = "FMPy casts the same way (C conversion)"
        )]
        let value = match var.ty {
            VarType::Real => Value::Real(x),
            // FMI 2.0 Booleans are C ints (FMPy truncates first),
            // FMI 3.0 ones C bools.
            VarType::Boolean if version == FmiVersion::V2 => Value::Boolean(x as i64 != 0),
            VarType::Boolean => Value::Boolean(x != 0.0),
            _ => Value::Integer(x as i64),
        };
        inst.set(var, &value)?;
    }
    Ok(())
}

/// Start values, initialisation mode with the inputs at the start, and
/// out of it again: FMPy's order (values settable after instantiation
/// first, the others in initialisation mode).
pub(crate) fn initialise(
    inst: &mut crate::Instance,
    opts: &Options,
    p: &Prepared,
    after_event: bool,
) -> Result<()> {
    let mut pending = Vec::new();
    for (var, value) in &p.starts {
        if var.settable_in_instantiated() {
            inst.set(var, value)?;
        } else {
            pending.push((var, value));
        }
    }
    inst.enter_initialization(opts.tolerance, p.start, Some(p.stop))?;
    for (var, value) in pending {
        inst.set(var, value)?;
    }
    apply_inputs(inst, opts, p, p.start, (true, true, after_event))?;
    inst.exit_initialization()
}

/// One recorded row: `t` and every recorded variable.
pub(crate) fn sample(
    inst: &mut crate::Instance,
    record: &[Variable],
    t: f64,
) -> Result<(f64, Vec<Value>)> {
    let mut row = Vec::with_capacity(record.len());
    for v in record {
        row.push(inst.get(v)?);
    }
    Ok((t, row))
}

/// Runs `fmu` (loaded) with `opts`, through the interface it was loaded
/// for ([`Fmu::load_interface`]; [`Fmu::load`] picks co-simulation if the
/// FMU has it). `progress` is called about every 10 % with the fraction
/// done.
///
/// # Errors
/// A bad option (unknown `--set` name, a value of the wrong type, a step
/// that is not positive), or a failure before the first step. A failure
/// during the run is returned inside the result (`error`) with the rows
/// recorded until then.
pub fn simulate(fmu: &Fmu, opts: &Options, progress: &mut dyn FnMut(f64)) -> Result<SimResult> {
    if fmu.interface() == Some(crate::Interface::ModelExchange) {
        return exchange::simulate(fmu, opts, progress);
    }
    let md = &fmu.model;
    let cs = md
        .co_simulation
        .as_ref()
        .ok_or_else(|| Error::NoSuchInterface {
            model: md.model_name.clone(),
            interface: "co-simulation",
        })?;
    let exp = md.default_experiment;
    let p = prepare(fmu, opts, |span| {
        default_interval(cs.fixed_internal_step_size.or(exp.step_size), span)
    })?;
    let (start, stop, step) = (p.start, p.stop, p.step);
    let mut inst = fmu.instantiate(&md.model_name)?;
    initialise(&mut inst, opts, &p, true)?;
    let mut out = SimResult {
        names: p.record.iter().map(|v| v.name.clone()).collect(),
        types: p.record.iter().map(|v| v.ty).collect(),
        rows: vec![sample(&mut inst, &p.record, start)?],
        terminated_at: None,
        error: None,
        steps: 0,
        solver_steps: None,
    };
    let next_event = |t: f64| p.next_event(t);
    let mut time = start;
    let mut n: u64 = 0;
    let mut next_report = 0.1;
    loop {
        if time > stop || isclose(time, stop) {
            break;
        }
        #[allow(
            clippy::cast_precision_loss,
            reason = "step counts stay far below 2^52"
        )]
        let next_regular = start + (n + 1) as f64 * step;
        let mut next = next_regular;
        let event = next_event(time);
        if cs.can_handle_variable_step && next > event && !isclose(next, event) {
            next = event;
        }
        if next > stop && !isclose(next, stop) {
            if cs.can_handle_variable_step {
                next = stop;
            } else {
                break;
            }
        }
        let h = next - time;
        if let Err(e) = apply_inputs(&mut inst, opts, &p, time, (true, true, true)) {
            out.error = Some(e.to_string());
            break;
        }
        match inst.do_step(time, h) {
            Ok(StepOutcome::Completed) => time = next,
            Ok(StepOutcome::Terminated {
                last_successful_time,
            }) => {
                time = last_successful_time;
                out.terminated_at = Some(time);
                out.steps += 1;
                match sample(&mut inst, &p.record, time) {
                    Ok(r) => out.rows.push(r),
                    Err(e) => out.error = Some(e.to_string()),
                }
                break;
            }
            Err(e) => {
                out.error = Some(e.to_string());
                break;
            }
        }
        out.steps += 1;
        match sample(&mut inst, &p.record, time) {
            Ok(r) => out.rows.push(r),
            Err(e) => {
                out.error = Some(e.to_string());
                break;
            }
        }
        if isclose(time, next_regular) {
            n += 1;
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
    if out.error.is_none()
        && let Err(e) = inst.terminate()
    {
        out.error = Some(e.to_string());
    }
    Ok(out)
}

/// Python's `repr` of a float (what FMPy's CSV holds): the shortest
/// round-trip digits, positional for exponents −4 … 15, `1e-05` style
/// otherwise, `1.0` for integral values, `nan`, `inf`.
#[must_use]
pub fn python_float(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf".into() } else { "-inf".into() };
    }
    if x == 0.0 {
        return if x.is_sign_negative() {
            "-0.0".into()
        } else {
            "0.0".into()
        };
    }
    let e = format!("{x:e}"); // shortest round-trip, e.g. "-1.2345e-5"
    let (mant, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let neg = mant.starts_with('-');
    let digits: String = mant.chars().filter(char::is_ascii_digit).collect();
    let mut s = String::new();
    if neg {
        s.push('-');
    }
    if (-4..16).contains(&exp) {
        if exp < 0 {
            s.push_str("0.");
            for _ in 0..(-exp - 1) {
                s.push('0');
            }
            s.push_str(&digits);
        } else {
            let point = usize::try_from(exp).unwrap_or(0) + 1;
            if digits.len() <= point {
                s.push_str(&digits);
                for _ in digits.len()..point {
                    s.push('0');
                }
                s.push_str(".0");
            } else {
                s.push_str(&digits[..point]);
                s.push('.');
                s.push_str(&digits[point..]);
            }
        }
    } else {
        s.push_str(&digits[..1]);
        if digits.len() > 1 {
            s.push('.');
            s.push_str(&digits[1..]);
        }
        let _ = write!(s, "e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs());
    }
    s
}

impl SimResult {
    /// The CSV text in FMPy's `write_csv` layout.
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = String::from("\"time\"");
        for n in &self.names {
            let _ = write!(s, ",\"{n}\"");
        }
        s.push('\n');
        for (t, row) in &self.rows {
            s.push_str(&python_float(*t));
            for v in row {
                s.push(',');
                match v {
                    Value::Real(x) => s.push_str(&python_float(*x)),
                    Value::Integer(i) => {
                        let _ = write!(s, "{i}");
                    }
                    Value::Boolean(b) => s.push_str(if *b { "True" } else { "False" }),
                    Value::String(t) => s.push_str(t),
                }
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
#[path = "simulate_tests.rs"]
mod tests;
