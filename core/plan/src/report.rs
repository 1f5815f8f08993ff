//! Judging the figures (see [`crate::verdict`]) and the JSON of a plan.

use serde_json::{Value, json};

use crate::arm::Arm;
use crate::pairs::{Body, Closest, Pair, Visits, pair};
use crate::verdict::{
    CLEARANCE_WARN_M, FAIL_BELOW_FRACTION, Findings, MARGIN_WARN, RCM_WARN_FRACTION,
    SIGMA_WARN_FACTOR, Verdict,
};
use crate::{ArmPlan, Extreme, Outcome, Plan};

/// Joint values as a workspace writes them.
pub(crate) fn joints(q: &[f64]) -> String {
    let v: Vec<String> = q.iter().map(|x| format!("{x:.6}")).collect();
    format!("[{}]", v.join(", "))
}

fn sample_text(o: &Outcome) -> String {
    let s = &o.sample;
    format!(
        "tilt {:.0}° toward {:.0}°, depth {:.0} mm, roll {:+.0}°",
        s.tilt_rad.to_degrees(),
        s.azimuth_rad.to_degrees(),
        s.depth_m * 1e3,
        s.roll_rad.to_degrees()
    )
}

pub(crate) fn judge_arm(
    arm: &Arm,
    outcomes: &[Outcome],
    fraction: f64,
    sigma: &Extreme,
    margin: (&Extreme, &str),
    rcm: &Extreme,
    f: &mut Findings,
) {
    if outcomes.is_empty() {
        return;
    }
    let missed: Vec<&Outcome> = outcomes.iter().filter(|o| !o.reached).collect();
    if let Some(first) = missed.first() {
        let v = if fraction < FAIL_BELOW_FRACTION {
            Verdict::Fail
        } else {
            Verdict::Warn
        };
        f.add(
            v,
            format!(
                "reaches {:.1} % of its task ({} of {} samples missed; e.g. {}: {})",
                (fraction * 1000.0).floor() / 10.0,
                missed.len(),
                outcomes.len(),
                sample_text(first),
                first.why.as_deref().unwrap_or("not reached")
            ),
        );
    }
    let threshold = arm.control.singularity_threshold;
    if sigma.value < SIGMA_WARN_FACTOR * threshold {
        let at = sigma
            .sample
            .map_or_else(|| "at its start".to_string(), |i| sample_text(&outcomes[i]));
        f.add(
            Verdict::Warn,
            format!(
                "σ_min(N) falls to {:.2e} ({at}), within {SIGMA_WARN_FACTOR}× of the controller's halt at {threshold:.0e}",
                sigma.value
            ),
        );
    }
    let (m, joint) = margin;
    if m.value < MARGIN_WARN {
        let at = m
            .sample
            .map_or_else(|| "at its start".to_string(), |i| sample_text(&outcomes[i]));
        f.add(
            Verdict::Warn,
            format!(
                "joint {joint} comes within {:.3} of its limit ({at}); the plan warns below {MARGIN_WARN}",
                m.value
            ),
        );
    }
    let bound = arm.safety.rcm_bound_m;
    if rcm.value > RCM_WARN_FRACTION * bound && rcm.value <= bound {
        f.add(
            Verdict::Warn,
            format!(
                "the RCM error reaches {:.2} mm, over half the supervisor's {:.1} mm bound",
                rcm.value * 1e3,
                bound * 1e3
            ),
        );
    }
}

/// Every pair of planned arms, and what they found.
pub(crate) fn pairs(arms: &[Arm], plans: &[ArmPlan]) -> (Vec<Pair>, Findings) {
    let bodies: Vec<Body> = arms.iter().map(Body::of).collect();
    let visits: Vec<Visits<'_>> = plans
        .iter()
        .map(|p| {
            let path = p
                .outcomes
                .iter()
                .enumerate()
                .flat_map(|(i, o)| o.path.iter().map(move |q| (i, q.as_slice())))
                .collect();
            (p.start.q.as_slice(), path)
        })
        .collect();
    let mut out = Vec::new();
    let mut f = Findings::default();
    for i in 0..arms.len() {
        for j in i + 1..arms.len() {
            let p = pair(
                [&arms[i], &arms[j]],
                [&bodies[i], &bodies[j]],
                [&visits[i], &visits[j]],
            );
            judge_pair(&p, plans, &mut f);
            out.push(p);
        }
    }
    (out, f)
}

fn where_text(c: &Closest, plans: &[ArmPlan]) -> String {
    match (&c.moving, c.sample) {
        (Some(who), Some(i)) => {
            let o = plans
                .iter()
                .find(|p| &p.name == who)
                .and_then(|p| p.outcomes.get(i));
            match o {
                Some(o) => format!("while {who} moves to {}", sample_text(o)),
                None => format!("while {who} moves"),
            }
        }
        _ => "as set up".to_string(),
    }
}

fn judge_pair(p: &Pair, plans: &[ArmPlan], f: &mut Findings) {
    let name = format!("{} and {}", p.a, p.b);
    if let Some(s) = &p.shafts
        && s.distance_m < p.shaft_margin_m
    {
        f.add(
            Verdict::Fail,
            format!(
                "{name}: their shafts come within {:.1} mm of each other {}, under the {:.0} mm shaft margin (the supervisors would hold both)",
                s.distance_m * 1e3,
                where_text(s, plans),
                p.shaft_margin_m * 1e3
            ),
        );
    }
    let b = &p.bodies;
    if b.distance_m <= 0.0 {
        f.add(
            Verdict::Fail,
            format!(
                "{name}: their bodies collide {} ({}'s {} and {}'s {} overlap by {:.0} mm)",
                where_text(b, plans),
                p.a,
                b.parts[0],
                p.b,
                b.parts[1],
                -b.distance_m * 1e3
            ),
        );
    } else if b.distance_m < CLEARANCE_WARN_M {
        f.add(
            Verdict::Warn,
            format!(
                "{name}: their bodies come within {:.0} mm {} ({}'s {} and {}'s {}; the plan warns below {:.0} mm)",
                b.distance_m * 1e3,
                where_text(b, plans),
                p.a,
                b.parts[0],
                p.b,
                b.parts[1],
                CLEARANCE_WARN_M * 1e3
            ),
        );
    }
}

fn closest_json(c: &Closest) -> Value {
    json!({
        "distance_mm": c.distance_m * 1e3,
        "moving": c.moving,
        "sample": c.sample,
        "q": c.q,
        "points": c.points,
        "parts": c.parts,
    })
}

fn extreme_json(e: &Extreme) -> Value {
    json!({ "sample": e.sample, "q": e.q })
}

impl Plan {
    /// The plan as JSON (docs/cli.md#trocar-plan lists every field).
    #[must_use]
    pub fn to_json(&self) -> Value {
        let robots: Vec<Value> = self
            .robots
            .iter()
            .map(|r| {
                let samples: Vec<Value> = r
                    .outcomes
                    .iter()
                    .map(|o| {
                        let u = o.sample.command();
                        json!({
                            "tilt_deg": o.sample.tilt_rad.to_degrees(),
                            "azimuth_deg": o.sample.azimuth_rad.to_degrees(),
                            "depth_mm": o.sample.depth_m * 1e3,
                            "roll_deg": o.sample.roll_rad.to_degrees(),
                            "u": [u.u_alpha, u.u_beta, u.u_gamma, u.u_z],
                            "target_m": o.target_m,
                            "reached": o.reached,
                            "why": o.why,
                            "time_s": o.time_s,
                            "tip_error_mm": o.tip_error_m * 1e3,
                            "min_sigma": o.min_sigma,
                            "min_joint_margin_rad": o.min_joint_margin.0,
                            "max_rcm_error_mm": o.max_rcm_error_m * 1e3,
                        })
                    })
                    .collect();
                json!({
                    "name": r.name,
                    "controller": r.controller.0,
                    "plugin": r.controller.1,
                    "verdict": r.findings.verdict(),
                    "reasons": r.findings.reasons(),
                    "start": {
                        "q": r.start.q,
                        "offset_mm": r.start.offset_m * 1e3,
                        "docked": r.start.docked,
                        "at_trocar": r.start.at_trocar,
                    },
                    "reachable_fraction": r.reachable_fraction,
                    "min_sigma": finite(r.min_sigma.value),
                    "min_sigma_at": extreme_json(&r.min_sigma),
                    "min_joint_margin_rad": finite(r.min_joint_margin.0.value),
                    "min_joint_margin_joint": r.min_joint_margin.1,
                    "min_joint_margin_at": extreme_json(&r.min_joint_margin.0),
                    "max_rcm_error_mm": r.max_rcm_error.value * 1e3,
                    "max_rcm_error_at": extreme_json(&r.max_rcm_error),
                    "steps": r.steps,
                    "samples": samples,
                })
            })
            .collect();
        let pairs: Vec<Value> = self
            .pairs
            .iter()
            .map(|p| {
                json!({
                    "a": p.a,
                    "b": p.b,
                    "min_distance_mm": p.bodies.distance_m * 1e3,
                    "min_distance_at": closest_json(&p.bodies),
                    "start_distance_mm": p.start_distance_m * 1e3,
                    "min_shaft_distance_mm": p.shafts.as_ref().map(|s| s.distance_m * 1e3),
                    "min_shaft_distance_at": p.shafts.as_ref().map(closest_json),
                    "shaft_margin_mm": p.shaft_margin_m * 1e3,
                })
            })
            .collect();
        let skipped: Vec<Value> = self
            .skipped
            .iter()
            .map(|s| json!({ "name": s.name, "why": s.why }))
            .collect();
        json!({
            "workspace": self.workspace,
            "robots": robots,
            "pairs": pairs,
            "skipped": skipped,
            "verdict": self.verdict(),
            "reasons": self.reasons(),
            "time_s": self.time_s,
            "steps": self.steps(),
        })
    }
}

/// JSON has no infinity: a figure never measured (no sample) is null.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}
