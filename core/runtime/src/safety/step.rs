//! Checking one command before the driver gets it: speed and acceleration
//! (the whole step scaled, its direction kept), position limits, the RCM
//! bound, the distance to other shafts, the singularity halt; and the
//! standing command of HOLD and FAULT.

use nalgebra::DMatrix;
use trocar_control::geometry::segment_distance;
use trocar_control::rcm::rcm_error;
use trocar_msg::{CommandMode, JointCommand};

use super::{RcmSetting, Supervisor};

/// The largest factor `s` in [0, 1] by which a step `dq` can be scaled so
/// that no joint exceeds its speed and — given the previous velocity `prev`
/// — its acceleration. With an acceleration limit no factor may exist (the
/// previous velocity cannot be left that fast even by standing still): the
/// speed-limited factor is then returned and the caller's acceleration
/// check refuses the step.
fn limit_factor(
    dq: &[f64],
    period: f64,
    velocity: &[f64],
    prev: &[f64],
    acceleration: Option<&[f64]>,
) -> f64 {
    let mut hi: f64 = 1.0;
    for (d, v) in dq.iter().zip(velocity) {
        let max = v * period;
        if d.abs() > max {
            hi = hi.min(max / d.abs());
        }
    }
    let Some(acc) = acceleration else {
        return hi;
    };
    // |s·v_i − p_i| ≤ a_i·T for every joint: an interval of s per joint.
    let mut lo: f64 = 0.0;
    let mut top = hi;
    for ((d, p), a) in dq.iter().zip(prev).zip(acc) {
        let v = d / period;
        let band = a * period;
        if v == 0.0 {
            if p.abs() > band {
                return hi;
            }
            continue;
        }
        let (x, y) = ((p - band) / v, (p + band) / v);
        lo = lo.max(x.min(y));
        top = top.min(x.max(y));
    }
    if lo <= top { top } else { hi }
}

impl Supervisor {
    /// The standing command of HOLD and FAULT.
    pub(super) fn standing(&mut self, now: u64) -> JointCommand {
        self.counts.holds_sent += 1;
        self.last_velocity.iter_mut().for_each(|v| *v = 0.0);
        match self.mode {
            CommandMode::Position => JointCommand {
                time_ns: now,
                mode: CommandMode::Position,
                values: self
                    .target
                    .clone()
                    .or_else(|| self.measured.clone())
                    .unwrap_or_else(|| vec![0.0; self.chain.dof()]),
            },
            CommandMode::Velocity => JointCommand {
                time_ns: now,
                mode: CommandMode::Velocity,
                values: vec![0.0; self.chain.dof()],
            },
        }
    }

    /// Whether the twist Jacobian's smallest singular value at `q` is at
    /// least `s`: `J Jᵀ − s² I` is positive definite, one 6×6 Cholesky
    /// instead of an SVD (the usual case, far from a singularity). `None`
    /// for a configuration the chain refuses.
    fn sigma_at_least(&mut self, q: &[f64], s: f64) -> Option<bool> {
        self.chain.twist_jacobian_into(q, &mut self.w).ok()?;
        let mut g = nalgebra::Matrix6::<f64>::identity() * (-s * s);
        for col in self.w.column_iter() {
            g.ger(1.0, &col, &col, 1.0);
        }
        Some(g.cholesky().is_some())
    }

    fn sigma_min(&mut self, q: &[f64]) -> Option<f64> {
        self.chain.twist_jacobian_into(q, &mut self.w).ok()?;
        let m = DMatrix::from_column_slice(6, self.chain.dof(), self.w.as_slice());
        m.singular_values().iter().copied().reduce(f64::min)
    }

    /// Checks (and scales) one command; the command to send, or why not.
    pub(super) fn check(&mut self, c: &JointCommand) -> Result<JointCommand, String> {
        let Some(from) = self.target.clone() else {
            return Err("no joint state yet".into());
        };
        let dq: Vec<f64> = match c.mode {
            CommandMode::Position => c.values.iter().zip(&from).map(|(a, b)| a - b).collect(),
            CommandMode::Velocity => c.values.iter().map(|v| v * self.period_s).collect(),
        };
        let s = limit_factor(
            &dq,
            self.period_s,
            &self.params.velocity,
            &self.last_velocity,
            self.params.acceleration.as_deref(),
        );
        if s < 1.0 {
            self.counts.scaled += 1;
        }
        let next: Vec<f64> = from.iter().zip(&dq).map(|(q, d)| q + s * d).collect();
        let velocity: Vec<f64> = dq.iter().map(|d| s * d / self.period_s).collect();
        if let Some(acc) = &self.params.acceleration {
            for (i, ((v, p), a)) in velocity
                .iter()
                .zip(&self.last_velocity)
                .zip(acc)
                .enumerate()
            {
                if (v - p).abs() > a * self.period_s * (1.0 + 1e-9) {
                    return Err(format!(
                        "joint {} would need {:.3} /s² (limit {a})",
                        i + 1,
                        (v - p) / self.period_s
                    ));
                }
            }
        }
        for (i, ((q, lo), hi)) in next
            .iter()
            .zip(&self.params.lower)
            .zip(&self.params.upper)
            .enumerate()
        {
            if q < lo || q > hi {
                return Err(format!(
                    "step refused: joint {} would go to {q:.4}, outside [{lo:.4}, {hi:.4}]",
                    i + 1
                ));
            }
        }
        if let Some(p) = self.p_rcm
            && self.params.rcm != RcmSetting::Off
        {
            let x = self.chain.fkm(&next).map_err(|e| e.to_string())?;
            let e = rcm_error(&x, p);
            if e > self.params.rcm_bound_m {
                return Err(format!(
                    "step refused: its RCM error would be {:.2} mm (bound {:.2} mm; an arm that holds nothing through a trocar sets [robots.safety] rcm = \"off\")",
                    e * 1e3,
                    self.params.rcm_bound_m * 1e3
                ));
            }
        }
        if !self.obstacles.is_empty()
            && let (Some(cur), Some(nxt)) = (self.shaft(&from), self.shaft(&next))
        {
            for (name, o) in &self.obstacles {
                let d_next = segment_distance(&nxt, o).0;
                let d_now = segment_distance(&cur, o).0;
                if self.closest.as_ref().is_none_or(|(d, _)| d_next < *d) {
                    self.closest = Some((d_next, name.clone()));
                }
                if d_next < self.params.shaft_margin_m && d_next < d_now {
                    return Err(format!(
                        "step refused: the shaft would come within {:.1} mm of {name}'s (margin {:.1} mm)",
                        d_next * 1e3,
                        self.params.shaft_margin_m * 1e3
                    ));
                }
            }
        }
        let threshold = self.params.singularity_sigma_min;
        if threshold > 0.0 && self.sigma_at_least(&next, threshold) == Some(true) {
            // Clear of the threshold: nothing to compare, no SVD (the value
            // at this target is taken when a later step needs it).
            self.sigma_computed = None;
        } else if threshold > 0.0 {
            let now_s = match self.sigma_target {
                Some(s) => s,
                None => self.sigma_min(&from).unwrap_or(0.0),
            };
            let next_s = self.sigma_min(&next).unwrap_or(0.0);
            self.sigma_computed = Some(next_s);
            if next_s < self.params.singularity_sigma_min && next_s < now_s {
                return Err(format!(
                    "step refused: singular configuration ahead (σ_min {next_s:.2e} < {:.1e}); reconfigure the arm",
                    self.params.singularity_sigma_min
                ));
            }
        }
        self.sigma_target = self.sigma_computed.take();
        self.target = Some(next.clone());
        self.last_velocity = velocity.clone();
        self.mode = c.mode;
        Ok(JointCommand {
            time_ns: c.time_ns,
            mode: c.mode,
            values: match c.mode {
                CommandMode::Position => next,
                CommandMode::Velocity => velocity,
            },
        })
    }
}
