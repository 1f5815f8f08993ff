//! The integrators of a model-exchange run.
//!
//! - **Euler**: FMPy's `ForwardEuler` to the bit — one explicit step per
//!   call (`x += (t_next − t)·ẋ`), state events found where an indicator
//!   changes sign between the ends of a step (never located inside it).
//! - **Adaptive**: the Dormand–Prince 5(4) pair with error control per
//!   state (`atol = rtol·nominal`, as FMPy gives CVode), a step limit, and
//!   state events located by bisection on the step's cubic Hermite
//!   interpolant to 1e-12 relative. Written here rather than taken from a
//!   crate: the ODE crates on crates.io (`ode_solvers`, `diffsol`,
//!   `russell_ode`) own the state vector and the right-hand side as a
//!   closure, while an FMU's right-hand side is a sequence of C calls
//!   (set time, set states, get derivatives) that can fail, and event
//!   location needs the indicators between solver stages; none of them
//!   offers root finding on such a system. The method is explicit, so a
//!   stiff model costs steps (the stability limit, about 3.3/λ) but stays
//!   accurate; docs/fmi.md says so.

use crate::{Error, Instance, Result};

/// How a model-exchange run is integrated (`"adaptive"` or `"euler"` in
/// a workspace's FMU instance).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Solver {
    /// Fixed-step explicit Euler, one step per output interval (or to the
    /// next event): FMPy's `solver="Euler"`, bit for bit.
    Euler,
    /// Dormand–Prince 5(4), error-controlled (relative tolerance default
    /// 1e-5 as FMPy's), with located state events: compared with FMPy's
    /// CVode.
    #[default]
    Adaptive,
}

impl Solver {
    /// "euler" or "adaptive".
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Euler => "euler",
            Self::Adaptive => "adaptive",
        }
    }
}

/// One integrator bound to a model-exchange instance.
pub(crate) trait Integrate {
    /// Integrates from `t` towards `t_next`: whether a state event stopped
    /// it, and the time reached (the FMU's states are those of that time;
    /// its time is set by the caller).
    fn step(&mut self, inst: &mut Instance, t: f64, t_next: f64) -> Result<(bool, f64)>;
    /// After event handling at `t` (states may have jumped).
    fn reset(&mut self, inst: &mut Instance, t: f64) -> Result<()>;
    /// Steps taken and rejected inside the calls, for solvers that choose
    /// their own.
    fn counts(&self) -> Option<(u64, u64)> {
        None
    }
}

/// Whether an indicator crossed zero from `a` to `b` (FMPy's rule: from
/// negative to ≥ 0, or from positive to ≤ 0).
fn crossed(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .any(|(&p, &z)| (p < 0.0 && z >= 0.0) || (p > 0.0 && z <= 0.0))
}

/// FMPy's `ForwardEuler`.
pub(crate) struct Euler {
    x: Vec<f64>,
    dx: Vec<f64>,
    z: Vec<f64>,
    prez: Vec<f64>,
}

impl Euler {
    pub(crate) fn new(inst: &mut Instance, nx: usize, nz: usize) -> Result<Self> {
        let mut z = vec![0.0; nz];
        inst.get_event_indicators(&mut z)?;
        Ok(Self {
            x: vec![0.0; nx],
            dx: vec![0.0; nx],
            prez: vec![0.0; nz],
            z,
        })
    }
}

impl Integrate for Euler {
    fn step(&mut self, inst: &mut Instance, t: f64, t_next: f64) -> Result<(bool, f64)> {
        inst.get_continuous_states(&mut self.x)?;
        inst.get_derivatives(&mut self.dx)?;
        let dt = t_next - t;
        for (x, dx) in self.x.iter_mut().zip(&self.dx) {
            *x += dt * dx;
        }
        inst.set_continuous_states(&self.x)?;
        self.prez.copy_from_slice(&self.z);
        inst.get_event_indicators(&mut self.z)?;
        Ok((crossed(&self.prez, &self.z), t_next))
    }

    fn reset(&mut self, _inst: &mut Instance, _t: f64) -> Result<()> {
        // FMPy's Euler keeps its indicators from before the event.
        Ok(())
    }
}

// The Dormand–Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Nørsett
// & Wanner, Solving ODEs I, table 5.2).
const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// The 5th-order weights minus the 4th-order ones (the error estimate).
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339_200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Dormand–Prince 5(4) with error control and located state events.
pub(crate) struct Adaptive {
    nz: usize,
    rtol: f64,
    atol: Vec<f64>,
    max_step: f64,
    /// The step the error control proposes next (`None`: choose afresh).
    h: Option<f64>,
    /// Steps taken and rejected, for the summary.
    accepted: u64,
    rejected: u64,
}

fn rms(v: impl Iterator<Item = f64>, n: usize) -> f64 {
    if n == 0 {
        return 0.0;
    }
    #[allow(clippy::cast_precision_loss, reason = "state counts are small")]
    let n = n as f64;
    (v.map(|x| x * x).sum::<f64>() / n).sqrt()
}

/// The right-hand side at `(t, x)` into `dx`.
fn rhs(inst: &mut Instance, t: f64, x: &[f64], dx: &mut [f64]) -> Result<()> {
    inst.set_time(t)?;
    inst.set_continuous_states(x)?;
    inst.get_derivatives(dx)
}

/// The cubic Hermite interpolant of a step from `(x0, f0)` to `(x1, f1)`
/// of length `h` at fraction `s`.
fn hermite(x0: &[f64], f0: &[f64], x1: &[f64], f1: &[f64], h: f64, s: f64, out: &mut [f64]) {
    for i in 0..out.len() {
        let d = x1[i] - x0[i];
        out[i] = (1.0 - s) * x0[i]
            + s * x1[i]
            + s * (s - 1.0) * ((1.0 - 2.0 * s) * d + (s - 1.0) * h * f0[i] + s * h * f1[i]);
    }
}

impl Adaptive {
    pub(crate) fn new(
        inst: &mut Instance,
        nx: usize,
        nz: usize,
        rtol: f64,
        max_step: f64,
    ) -> Result<Self> {
        let mut atol = vec![1.0; nx];
        if nx > 0 {
            inst.get_nominals(&mut atol)?;
        }
        for a in &mut atol {
            *a = rtol * a.abs().max(f64::MIN_POSITIVE);
        }
        Ok(Self {
            nz,
            rtol,
            atol,
            max_step,
            h: None,
            accepted: 0,
            rejected: 0,
        })
    }

    fn scale(&self, i: usize, a: f64, b: f64) -> f64 {
        self.atol[i] + self.rtol * a.abs().max(b.abs())
    }

    /// Hairer's starting step: from the sizes of x, ẋ and ẍ (one extra
    /// derivative evaluation).
    fn first_step(
        &self,
        inst: &mut Instance,
        t: f64,
        x: &[f64],
        f0: &[f64],
        span: f64,
    ) -> Result<f64> {
        let n = x.len();
        let d0 = rms((0..n).map(|i| x[i] / self.scale(i, x[i], 0.0)), n);
        let d1 = rms((0..n).map(|i| f0[i] / self.scale(i, x[i], 0.0)), n);
        let mut h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        h0 = h0.min(span).min(self.max_step);
        let y1: Vec<f64> = (0..n).map(|i| x[i] + h0 * f0[i]).collect();
        let mut f1 = vec![0.0; n];
        rhs(inst, t + h0, &y1, &mut f1)?;
        let d2 = rms(
            (0..n).map(|i| (f1[i] - f0[i]) / self.scale(i, x[i], 0.0)),
            n,
        ) / h0;
        let h1 = if d1.max(d2) <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / d1.max(d2)).powf(0.2)
        };
        Ok((100.0 * h0).min(h1).min(self.max_step))
    }
}

impl Integrate for Adaptive {
    fn step(&mut self, inst: &mut Instance, t: f64, t_next: f64) -> Result<(bool, f64)> {
        let nx = self.atol.len();
        let mut x = vec![0.0; nx];
        inst.get_continuous_states(&mut x)?;
        let mut k = vec![vec![0.0; nx]; 7];
        let mut y = vec![0.0; nx];
        let mut x5 = vec![0.0; nx];
        let mut z0 = vec![0.0; self.nz];
        let mut z1 = vec![0.0; self.nz];
        rhs(inst, t, &x, &mut k[0])?;
        inst.get_event_indicators(&mut z0)?;
        let mut now = t;
        let mut h = match self.h {
            Some(h) => h,
            None => self.first_step(inst, t, &x, &k[0], t_next - t)?,
        };
        while now < t_next && !super::isclose(now, t_next) {
            let left = t_next - now;
            let clipped = h >= left || left - h <= 1e-10 * left;
            let hs = if clipped { left } else { h };
            for s in 1..7 {
                for i in 0..nx {
                    let mut acc = 0.0;
                    for (j, kj) in k.iter().enumerate().take(s) {
                        acc += A[s][j] * kj[i];
                    }
                    y[i] = x[i] + hs * acc;
                }
                rhs(inst, now + C[s] * hs, &y, &mut k[s])?;
                if s == 6 {
                    x5.copy_from_slice(&y);
                }
            }
            let err = rms(
                (0..nx).map(|i| {
                    let e: f64 = (0..7).map(|j| E[j] * k[j][i]).sum::<f64>() * hs;
                    e / self.scale(i, x[i], x5[i])
                }),
                nx,
            );
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err.is_nan() || err > 1.0 {
                self.rejected += 1;
                h = hs * factor.min(1.0);
                if h <= 1e-14 * now.abs().max(1.0) || !h.is_finite() {
                    return Err(Error::Value(format!(
                        "the adaptive solver's step fell below 1e-14 s at t = {now} (error {err:e}): the model may be singular there; try --solver euler with a small --step"
                    )));
                }
                continue;
            }
            self.accepted += 1;
            // The last stage left the FMU at (now + hs, x5).
            inst.get_event_indicators(&mut z1)?;
            if crossed(&z0, &z1) {
                // Locate the first crossing on the step's interpolant.
                let (mut a, mut b) = (0.0f64, 1.0f64);
                let mut za = z0.clone();
                let mut zm = vec![0.0; self.nz];
                let mut xm = vec![0.0; nx];
                while (b - a) * hs > 1e-12 * now.abs().max(hs).max(1e-3) {
                    let m = 0.5 * (a + b);
                    hermite(&x, &k[0], &x5, &k[6], hs, m, &mut xm);
                    inst.set_time(now + m * hs)?;
                    inst.set_continuous_states(&xm)?;
                    inst.get_event_indicators(&mut zm)?;
                    if crossed(&za, &zm) {
                        b = m;
                    } else {
                        a = m;
                        za.copy_from_slice(&zm);
                    }
                }
                hermite(&x, &k[0], &x5, &k[6], hs, b, &mut xm);
                let te = if b >= 1.0 { now + hs } else { now + b * hs };
                inst.set_time(te)?;
                inst.set_continuous_states(&xm)?;
                self.h = Some(h);
                return Ok((true, te));
            }
            now = if clipped { t_next } else { now + hs };
            x.copy_from_slice(&x5);
            let (first, rest) = k.split_at_mut(1);
            first[0].copy_from_slice(&rest[5]);
            z0.copy_from_slice(&z1);
            if !clipped || factor < 1.0 {
                h = (hs * factor).min(self.max_step);
            }
        }
        self.h = Some(h);
        inst.set_time(t_next)?;
        inst.set_continuous_states(&x)?;
        Ok((false, t_next))
    }

    fn counts(&self) -> Option<(u64, u64)> {
        Some((self.accepted, self.rejected))
    }

    fn reset(&mut self, inst: &mut Instance, _t: f64) -> Result<()> {
        self.h = None;
        let nx = self.atol.len();
        if nx > 0 {
            let mut nominal = vec![1.0; nx];
            inst.get_nominals(&mut nominal)?;
            for (a, n) in self.atol.iter_mut().zip(nominal) {
                *a = self.rtol * n.abs().max(f64::MIN_POSITIVE);
            }
        }
        Ok(())
    }
}
