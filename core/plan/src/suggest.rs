//! `trocar plan --suggest`: base placements on the floor for the arms that
//! fail or warn, searched for the best worst margin, written as a
//! workspace diff (and into the file only on request).
//!
//! The search keeps each arm's trocar where it is (the point and the
//! insertion axis) and tries bases on the floor plane (the base's current
//! height) on rings 0.3 … 1.0 m around the trocar, every 30°, with the base
//! turned every 30° about the vertical, inside the robot's `plan.area_m`
//! (default: 1 m around the trocar). Each candidate is docked onto the
//! trocar (joints that put the effector there); the docked ones are
//! driven through a preview of the task (the cone's edge at both ends of
//! the depths, [`crate::cone::preview`]) and ranked by its worst margin and
//! their start's clearance to the other arms; the best few are planned in
//! full. The winner is the one with the best verdict, then the largest
//! worst margin.

use trocar_dq::Quaternion;

use crate::arm::Arm;
use crate::drive::{dock_within, joint_margin};
use crate::pairs::{Body, Visits, pair};
use crate::verdict::{
    CLEARANCE_WARN_M, MARGIN_WARN, RCM_WARN_FRACTION, SIGMA_WARN_FACTOR, Verdict,
};
use crate::{ArmPlan, Error, Plan, Result, cone, plan_arm, plan_arm_on};

/// Candidates planned in full per robot.
const FINALISTS: usize = 6;

/// Start configurations to dock from: `initial_joints`, the middle of the
/// limits, and the start with each joint in turn flipped toward the other
/// side of its range (the arm's other "elbow" solutions).
#[must_use]
pub fn seeds(arm: &Arm) -> Vec<Vec<f64>> {
    let joints = arm.chain.joints();
    let clamp = |q: Vec<f64>| -> Vec<f64> {
        q.iter()
            .zip(joints)
            .map(|(v, j)| v.clamp(j.limits.lower, j.limits.upper))
            .collect()
    };
    let q0 = clamp(arm.initial_joints.clone());
    let mid: Vec<f64> = joints
        .iter()
        .map(|j| {
            let (lo, hi) = (j.limits.lower, j.limits.upper);
            if lo.is_finite() && hi.is_finite() {
                (lo + hi) / 2.0
            } else {
                0.0
            }
        })
        .collect();
    let mut out = vec![q0.clone(), clamp(mid)];
    for i in [0, 1, 3] {
        if i < q0.len() {
            let mut q = q0.clone();
            q[i] = -q[i];
            out.push(clamp(q));
        }
    }
    out
}

/// A suggested placement of one robot.
#[derive(Debug, Clone)]
pub struct Suggestion {
    /// The robot.
    pub robot: String,
    /// Its index in `[[robots]]`.
    pub index: usize,
    /// The new `base`, as the workspace writes it.
    pub base: toml::Table,
    /// The new `initial_joints` (the effector on the trocar).
    pub initial_joints: Vec<f64>,
    /// The robot's plan there.
    pub plan: ArmPlan,
}

fn round(x: f64, digits: i32) -> f64 {
    let s = 10f64.powi(digits);
    (x * s).round() / s
}

/// The base table for a floor position and a turn about z of the old
/// base's orientation.
fn base_table(x: f64, y: f64, z: f64, rotation: Quaternion) -> toml::Table {
    let angle = rotation.rotation_angle();
    let axis = if angle.abs() < 1e-12 {
        [0.0, 0.0, 1.0]
    } else {
        rotation.rotation_axis()
    };
    let mut t = toml::Table::new();
    let arr = |v: &[f64], d: i32| {
        toml::Value::Array(v.iter().map(|x| toml::Value::Float(round(*x, d))).collect())
    };
    t.insert("translation".into(), arr(&[x, y, z], 4));
    t.insert("axis".into(), arr(&axis, 6));
    t.insert("angle".into(), toml::Value::Float(round(angle, 6)));
    t
}

/// How much an arm's plan has to spare, in units of the warning
/// thresholds (≥ 1: nothing warns), its reach first: each tenth of the
/// task missed counts as one whole threshold.
fn spare(p: &ArmPlan, arm: &Arm) -> f64 {
    let reach = 10.0 * (p.reachable_fraction - 1.0);
    let margin = p.min_joint_margin.0.value / MARGIN_WARN;
    let sigma = p.min_sigma.value / (SIGMA_WARN_FACTOR * arm.control.singularity_threshold);
    let rcm = RCM_WARN_FRACTION * arm.safety.rcm_bound_m / p.max_rcm_error.value.max(1e-12);
    if reach < 0.0 {
        reach
    } else {
        margin.min(sigma).min(rcm)
    }
}

/// `f` of each of `items`, on as many threads as the machine has cores.
fn par_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let chunk = items.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .chunks(chunk)
            .map(|c| s.spawn(|| c.iter().map(&f).collect::<Vec<R>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    })
}

/// The spare of `arm` (at its start) on its task's preview
/// ([`cone::preview`]), its bodies and shaft moving through it clear of
/// the `others` at their starts.
fn preview_spare(arm: &Arm, body: &Body, others: &[(&Arm, Body, &[f64])]) -> f64 {
    let plan = plan_arm_on(arm, &cone::preview(&arm.task));
    let mut s = spare(&plan, arm);
    let path: Vec<(usize, &[f64])> = plan
        .outcomes
        .iter()
        .enumerate()
        .flat_map(|(i, o)| o.path.iter().map(move |q| (i, q.as_slice())))
        .collect();
    let visits: Visits<'_> = (plan.start.q.as_slice(), path);
    for (other, other_body, start) in others {
        let still: Visits<'_> = (start, Vec::new());
        let p = pair([arm, other], [body, other_body], [&visits, &still]);
        s = s.min(p.bodies.distance_m / CLEARANCE_WARN_M);
        if let Some(sh) = &p.shafts {
            s = s.min(sh.distance_m / p.shaft_margin_m.max(1e-9));
        }
    }
    s
}

/// The room's verdict and spare for robot `i`: its own plan and every
/// pair it is in (body clearance and shaft distance, in units of their
/// thresholds).
fn judge(arms: &[Arm], plans: &[ArmPlan], i: usize) -> (Verdict, f64) {
    let (pairs, findings) = crate::report::pairs(arms, plans);
    let name = &arms[i].name;
    let mut v = plans[i].findings.verdict();
    let mut s = spare(&plans[i], &arms[i]);
    for p in pairs.iter().filter(|p| &p.a == name || &p.b == name) {
        s = s.min(p.bodies.distance_m / CLEARANCE_WARN_M);
        if let Some(sh) = &p.shafts {
            s = s.min(sh.distance_m / p.shaft_margin_m.max(1e-9));
        }
    }
    for (fv, reason) in &findings.items {
        let involved = pairs
            .iter()
            .filter(|p| &p.a == name || &p.b == name)
            .any(|p| reason.starts_with(&format!("{} and {}:", p.a, p.b)));
        if involved {
            v = v.max(*fv);
        }
    }
    (v, s)
}

/// A placement for robot `i` among the others (at their plans), better
/// than where it stands, or `None`. `progress` hears how the search goes.
fn place(
    arms: &[Arm],
    plans: &[ArmPlan],
    i: usize,
    progress: &(dyn Fn(&str) + Sync),
) -> Option<Suggestion> {
    let arm = &arms[i];
    let p = arm.trocar.translation();
    let z0 = arm.room_base.translation()[2];
    let r0 = arm.room_base.rotation();
    let x_axis = r0.rotate([1.0, 0.0, 0.0]);
    let yaw0 = x_axis[1].atan2(x_axis[0]);
    let area = arm
        .task
        .area_m
        .unwrap_or([[p[0] - 1.0, p[1] - 1.0], [p[0] + 1.0, p[1] + 1.0]]);
    let body = Body::of(arm);
    let others: Vec<(&Arm, Body, &[f64])> = arms
        .iter()
        .zip(plans)
        .filter(|(a, _)| a.name != arm.name)
        .map(|(a, pl)| (a, Body::of(a), pl.start.q.as_slice()))
        .collect();
    let mut docked = Vec::new();
    let mut tried = 0usize;
    for ri in 3..=10 {
        let r = f64::from(ri) / 10.0;
        for k in 0..12 {
            let th = f64::from(k) * std::f64::consts::PI / 6.0;
            let (x, y) = (p[0] + r * th.cos(), p[1] + r * th.sin());
            if x < area[0][0] || x > area[1][0] || y < area[0][1] || y > area[1][1] {
                continue;
            }
            for w in 0..12 {
                let yaw = f64::from(w) * std::f64::consts::PI / 6.0;
                let turn = Quaternion::from_axis_angle([0.0, 0.0, 1.0], yaw - yaw0);
                let table = base_table(x, y, z0, turn * r0);
                let Ok(base) = trocar_kinematics::frame_from_table(
                    std::path::Path::new("a suggested base"),
                    &table,
                ) else {
                    continue;
                };
                tried += 1;
                let moved = arm.moved_to(base);
                let d = dock_within(&moved.chain, &arm.trocar, &seeds(&moved), 200);
                if !d.docked() {
                    continue;
                }
                let score = joint_margin(&moved.chain, &d.q).0 / MARGIN_WARN;
                docked.push((score, table, moved, d.q));
            }
        }
    }
    progress(&format!(
        "{}: {} base placements tried, {} reach the trocar; previewing their task, planning the best {FINALISTS}",
        arm.name,
        tried,
        docked.len()
    ));
    let previews = par_map(&docked, |(_, _, moved, q)| {
        let mut m = moved.clone();
        m.initial_joints.clone_from(q);
        preview_spare(&m, &body, &others)
    });
    for (d, p) in docked.iter_mut().zip(previews) {
        d.0 = d.0.min(p);
    }
    docked.sort_by(|a, b| b.0.total_cmp(&a.0));
    docked.truncate(FINALISTS);
    // Where it stands now is the mark to beat.
    let mut best: Option<(Verdict, f64, Option<Suggestion>)> = {
        let (v, s) = judge(arms, plans, i);
        Some((v, s, None))
    };
    for (_, table, mut moved, q) in docked {
        moved.initial_joints.clone_from(&q);
        let plan = plan_arm(&moved);
        let mut room = arms.to_vec();
        room[i] = moved;
        let mut room_plans = plans.to_vec();
        room_plans[i] = plan.clone();
        let (v, s) = judge(&room, &room_plans, i);
        let better = best
            .as_ref()
            .is_none_or(|(bv, bs, _)| v < *bv || (v == *bv && s > *bs));
        if better {
            let q6: Vec<f64> = q.iter().map(|x| round(*x, 6)).collect();
            best = Some((
                v,
                s,
                Some(Suggestion {
                    robot: arm.name.clone(),
                    index: arm.index,
                    base: table,
                    initial_joints: q6,
                    plan,
                }),
            ));
        }
    }
    best.and_then(|(_, _, s)| s)
}

/// The robots to move: those that fail or warn on their own, and for a
/// pair that does, its second robot.
fn to_move(plan: &Plan) -> Vec<String> {
    let mut names: Vec<String> = plan
        .robots
        .iter()
        .filter(|r| r.findings.verdict() > Verdict::Ok)
        .map(|r| r.name.clone())
        .collect();
    for (v, reason) in &plan.pair_findings.items {
        if *v == Verdict::Ok {
            continue;
        }
        for p in &plan.pairs {
            if reason.starts_with(&format!("{} and {}:", p.a, p.b))
                && !names.contains(&p.a)
                && !names.contains(&p.b)
            {
                names.push(p.b.clone());
            }
        }
    }
    names
}

/// Placements for the robots of `plan` that fail or warn (see the module
/// docs), one robot after the other, each among the others as they stand
/// (or as already moved); a robot is moved only where the room does better.
#[must_use]
pub fn suggest(arms: &[Arm], plan: &Plan, progress: &(dyn Fn(&str) + Sync)) -> Vec<Suggestion> {
    let names = to_move(plan);
    let mut room: Vec<Arm> = arms.to_vec();
    let mut plans: Vec<ArmPlan> = plan.robots.clone();
    let mut out = Vec::new();
    for name in names {
        let Some(i) = room.iter().position(|a| a.name == name) else {
            continue;
        };
        let Some(s) = place(&room, &plans, i, progress) else {
            progress(&format!(
                "{name}: no placement does better than where it stands"
            ));
            continue;
        };
        if let Ok(base) =
            trocar_kinematics::frame_from_table(std::path::Path::new("a suggested base"), &s.base)
        {
            room[i] = room[i].moved_to(base);
            room[i].initial_joints.clone_from(&s.initial_joints);
            plans[i] = s.plan.clone();
        }
        out.push(s);
    }
    out
}

/// `src` (the workspace's text) with the suggestions written in: each
/// robot's `base` and `initial_joints` replaced, everything else (comments,
/// layout) kept.
///
/// # Errors
/// [`Error::Workspace`] when the text is not TOML or has no such robot.
pub fn apply(src: &str, suggestions: &[Suggestion]) -> Result<String> {
    let mut doc: toml_edit::DocumentMut = src
        .parse()
        .map_err(|e| Error::Workspace(format!("the workspace is not TOML: {e}")))?;
    let robots = doc
        .get_mut("robots")
        .and_then(toml_edit::Item::as_array_of_tables_mut)
        .ok_or_else(|| Error::Workspace("the workspace has no [[robots]]".into()))?;
    for s in suggestions {
        let r = robots.get_mut(s.index).ok_or_else(|| {
            Error::Workspace(format!("no robot #{} ({}) to move", s.index + 1, s.robot))
        })?;
        let mut base = toml_edit::InlineTable::new();
        for (k, v) in &s.base {
            let value: toml_edit::Value = match v {
                toml::Value::Array(a) => a
                    .iter()
                    .filter_map(toml::Value::as_float)
                    .collect::<toml_edit::Array>()
                    .into(),
                toml::Value::Float(f) => (*f).into(),
                other => other.to_string().into(),
            };
            base.insert(k, value);
        }
        r["base"] = toml_edit::value(base);
        let q: toml_edit::Array = s.initial_joints.iter().copied().collect();
        r["initial_joints"] = toml_edit::value(q);
    }
    Ok(doc.to_string())
}

/// A unified diff of `old` → `new`, as `diff -u` prints it.
#[must_use]
pub fn diff(path: &str, old: &str, new: &str) -> String {
    similar::TextDiff::from_lines(old, new)
        .unified_diff()
        .context_radius(2)
        .header(path, &format!("{path} (suggested)"))
        .to_string()
}
