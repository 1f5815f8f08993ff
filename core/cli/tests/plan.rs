//! `trocar plan`: rooms that plan, rooms that do not and why, suggestions
//! that fix them, and the plan's claims checked against `trocar run`.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

mod common;
use std::path::{Path, PathBuf};

use common::{repo, trocar};
use serde_json::Value;

/// A fresh directory for one test's files.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trocar-plan-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `trocar plan ARGS --json`: exit status, the JSON, stderr.
fn plan(args: &[&str]) -> (Option<i32>, Value, String) {
    let mut all = vec!["plan"];
    all.extend_from_slice(args);
    all.push("--json");
    let out = trocar(&all);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "{stderr}");
    let v = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{all:?}: not JSON ({e}): {stderr}"));
    (out.status.code(), v, stderr)
}

fn robot<'a>(v: &'a Value, name: &str) -> &'a Value {
    v["robots"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("no robot {name} in {v}"))
}

fn pair<'a>(v: &'a Value, a: &str, b: &str) -> &'a Value {
    v["pairs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["a"] == a && p["b"] == b)
        .unwrap_or_else(|| panic!("no pair {a}–{b} in {v}"))
}

fn reasons(v: &Value) -> Vec<String> {
    v["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap().to_string())
        .collect()
}

/// `s` with `from` replaced by `to`; `from` must be there: an edit that
/// silently did nothing would test the unedited room.
fn edit(s: &str, from: &str, to: &str) -> String {
    assert!(s.contains(from), "the room no longer has {from:?}");
    s.replace(from, to)
}

/// `s` without its `plan = …` lines: each robot's default task.
fn without_plan_tables(s: &str) -> String {
    assert!(s.contains("\nplan = "), "the room has no plan tables");
    s.lines()
        .filter(|l| !l.starts_with("plan = "))
        .collect::<Vec<_>>()
        .join("\n")
}

/// `workspaces/or-three-arms.toml` edited by `edit`, written next to it
/// (its model paths are relative) under `dir`.
fn room_variant(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let src = std::fs::read_to_string(repo().join("workspaces/or-three-arms.toml")).unwrap();
    let abs = repo().join("workspaces/robots");
    let src = src.replace("\"robots/", &format!("\"{}/", abs.display()));
    let f = dir.join(name);
    std::fs::write(&f, edit(src)).unwrap();
    f
}

/// A one-camera room at 100 Hz: the thesis' LWA3 with its endoscope, the
/// RCM camera controller, a scripted surgeon sending `u` from the start.
fn camera_room(robot_extra: &str, u: [f64; 4], plan: &str) -> String {
    let model = repo().join("workspaces/robots/schunk-lwa3-endoscope.toml");
    format!(
        r#"# a test room
name = "plan-camera"

[clock]
mode = "simulated"
rate_hz = 100.0
duration_s = 5.5

[[robots]]
name = "camera_arm"
model = "{}"
initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]
{robot_extra}
plan = {plan}

[[instances]]
name = "surgeon"
plugin = "input-script"
[instances.config]
keys = [{{ t = 0.0, u = [{}, {}, {}, {}] }}]

[[instances]]
name = "camera_controller"
plugin = "controller-camera-rcm"
robot = "camera_arm"
[instances.config]
gain = 10.0

[[instances]]
name = "camera_arm_driver"
plugin = "driver-sim"
robot = "camera_arm"

[[instances]]
name = "tracker"
plugin = "sink-tracker"
robot = "camera_arm"

[[bindings]]
from = "surgeon/camera_command"
to = "camera_controller/camera_command"
[[bindings]]
from = "camera_arm_driver/joint_state"
to = "camera_controller/joint_state"
[[bindings]]
from = "camera_controller/joint_command"
to = "camera_arm_driver/joint_command"
[[bindings]]
from = "camera_arm_driver/joint_state"
to = "tracker/joint_state"
[[bindings]]
from = "surgeon/camera_command"
to = "tracker/camera_command"
"#,
        model.display(),
        u[0],
        u[1],
        u[2],
        u[3]
    )
}

#[test]
fn the_three_arm_room_is_planned_in_seconds_and_its_findings_name_robot_and_place() {
    let (code, v, stderr) = plan(&["workspaces/or-three-arms.toml"]);
    for r in v["robots"].as_array().unwrap() {
        println!(
            "{}: {} reached {:.3}, σ_min {:.2e}, joint margin {:.3} rad, RCM {:.3} mm",
            r["name"],
            r["verdict"],
            r["reachable_fraction"].as_f64().unwrap(),
            r["min_sigma"].as_f64().unwrap(),
            r["min_joint_margin_rad"].as_f64().unwrap(),
            r["max_rcm_error_mm"].as_f64().unwrap()
        );
        assert_eq!(r["samples"].as_array().unwrap().len(), 225);
        // Every arm reaches its whole task, with room to its limits.
        assert_eq!(r["reachable_fraction"], 1.0, "{}", r["name"]);
        assert!(r["min_joint_margin_rad"].as_f64().unwrap() > 0.1);
    }
    for p in v["pairs"].as_array().unwrap() {
        println!(
            "{} – {}: bodies {:.1} mm as set up, {:.1} mm at the closest; shafts {:.1} mm",
            p["a"],
            p["b"],
            p["start_distance_mm"].as_f64().unwrap(),
            p["min_distance_mm"].as_f64().unwrap(),
            p["min_shaft_distance_mm"].as_f64().unwrap()
        );
        assert!(p["min_distance_mm"].as_f64().unwrap() > 0.0, "{p}");
    }
    println!(
        "verdict {} in {:.2} s ({} steps)\n{:#?}\n{stderr}",
        v["verdict"],
        v["time_s"],
        v["steps"],
        reasons(&v)
    );
    // Its task fits with room to spare everywhere: nothing warns.
    assert_eq!(v["verdict"], "ok", "{:?}", reasons(&v));
    assert_eq!(code, Some(0));
    for r in v["robots"].as_array().unwrap() {
        assert_eq!(r["verdict"], "ok", "{}", r["name"]);
    }
    assert!(reasons(&v).is_empty(), "{:?}", reasons(&v));
    for p in v["pairs"].as_array().unwrap() {
        assert!(p["min_distance_mm"].as_f64().unwrap() >= 50.0, "{p}");
    }
    assert!(v["steps"].as_u64().unwrap() > 50_000);
}

#[test]
fn the_three_arm_room_warns_at_the_default_cone_and_fails_as_first_placed_naming_why() {
    let dir = scratch("defaults");
    // The default task (±30°, 20–120 mm): the instruments' wrists pass
    // within 5 cm of the camera arm's, and the camera's σ_min(N) comes
    // within a decade of its halt. Warnings: exit status 0.
    let f = room_variant(&dir, "defaults.toml", |s| without_plan_tables(&s));
    let (code, v, _) = plan(&[f.to_str().unwrap()]);
    let r = reasons(&v);
    println!("{r:#?}");
    assert_eq!(v["verdict"], "warn");
    assert_eq!(code, Some(0));
    assert!(
        r.iter().any(
            |r| r.starts_with("warn: camera_arm and tool_left: their bodies come within")
                && r.contains("tilt 30°")
        ),
        "{r:?}"
    );
    assert!(
        r.iter()
            .any(|r| r.starts_with("camera_arm: warn: σ_min(N) falls to")),
        "{r:?}"
    );
    // As the room was first placed (the thesis' start on the room's
    // origin, the instruments straight down): the wrists' housings overlap
    // as set up, and tilting the view up straightens the LWA3's elbow.
    let f = room_variant(&dir, "first.toml", |s| {
        let s = edit(
            &s,
            "initial_joints = [-0.302807, -0.059424, 0.285852, 1.875838, 0.020582, 1.181250, -0.022712]\nbase = { translation = [0.25, 0.0, 0.0] }",
            "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]",
        );
        let s = edit(
            &s,
            "initial_joints = [0.000000, 0.412993, 0.000000, 1.067553, 0.000000, 0.130960, 0.000000]",
            "initial_joints = [0.0, 0.2, 0.0, 1.4, 0.0, 1.2, 0.0]",
        );
        let s = edit(&s, "[0.5529, 0.8600, 0.2]", "[0.5529, 0.6330, 0.0891]");
        let s = edit(&s, "[0.5529, -0.8600, 0.2]", "[0.5529, -0.6330, 0.0891]");
        without_plan_tables(&s)
    });
    let (code, v, _) = plan(&[f.to_str().unwrap()]);
    assert_eq!(code, Some(1));
    let cam_left = pair(&v, "camera_arm", "tool_left");
    println!(
        "first placement: camera–tool_left bodies {:.1} mm as set up",
        cam_left["start_distance_mm"].as_f64().unwrap()
    );
    assert!(
        cam_left["start_distance_mm"].as_f64().unwrap() < 0.0,
        "{cam_left}"
    );
    assert_eq!(cam_left["min_distance_at"]["parts"][0], "joint housing");
    let cam = robot(&v, "camera_arm");
    assert!(cam["reachable_fraction"].as_f64().unwrap() < 0.9);
    let missed: Vec<&Value> = cam["samples"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["reached"] == false)
        .collect();
    assert!(
        missed
            .iter()
            .all(|s| s["why"].as_str().unwrap().contains("near a singularity")),
        "{missed:?}"
    );
    // The elbow (joint 4) is what straightens.
    let q = cam["min_sigma_at"]["q"].as_array().unwrap();
    assert!(q[3].as_f64().unwrap().abs() < 0.1, "{q:?}");
}

#[test]
fn a_camera_arm_moved_away_from_its_trocar_fails_and_says_which_and_why() {
    let dir = scratch("moved");
    let f = room_variant(&dir, "moved.toml", |s| {
        edit(
            &s,
            "base = { translation = [0.25, 0.0, 0.0] }\n",
            "base = { translation = [-1.25, 0.0, 0.0] }\ntrocar = { point = [0.5529116961407823, 0.0, 0.18404863129118407] }\n",
        )
    });
    let (code, v, _) = plan(&[f.to_str().unwrap()]);
    assert_eq!(code, Some(1));
    assert_eq!(v["verdict"], "fail");
    let cam = robot(&v, "camera_arm");
    assert_eq!(cam["verdict"], "fail");
    assert_eq!(cam["start"]["at_trocar"], false);
    assert!(cam["samples"].as_array().unwrap().is_empty());
    let r = reasons(&v);
    let why = r
        .iter()
        .find(|r| r.starts_with("camera_arm: fail: cannot reach its trocar"))
        .unwrap_or_else(|| panic!("{r:?}"));
    println!("{why}");
    assert!(why.contains("base 1.81 m from the trocar point"), "{why}");
    // The other arms are planned as before.
    assert_eq!(
        robot(&v, "tool_left")["samples"].as_array().unwrap().len(),
        225
    );
}

#[test]
fn two_arms_whose_shafts_cross_are_under_the_shaft_limit_and_the_verdict_says_so() {
    let dir = scratch("cross");
    // tool_right 0.32 m toward tool_left: its trocar lands on tool_left's,
    // the shafts leaning across each other through it.
    let f = room_variant(&dir, "cross.toml", |s| {
        edit(
            &s,
            "translation = [0.5529, -0.8600, 0.2]",
            "translation = [0.5529, -0.5400, 0.2]",
        )
    });
    let (code, v, _) = plan(&[f.to_str().unwrap()]);
    assert_eq!(code, Some(1));
    let p = pair(&v, "tool_left", "tool_right");
    let d = p["min_shaft_distance_mm"].as_f64().unwrap();
    let margin = p["shaft_margin_mm"].as_f64().unwrap();
    println!("shafts {d:.3} mm apart, margin {margin} mm");
    assert!(d < margin, "{p}");
    assert!(
        reasons(&v).iter().any(|r| r
            .starts_with("fail: tool_left and tool_right: their shafts come within")
            && r.contains("under the 10 mm shaft margin")),
        "{:?}",
        reasons(&v)
    );
    // The unmoved room's pair is far apart.
    let (_, v0, _) = plan(&["workspaces/or-three-arms.toml"]);
    let d0 = pair(&v0, "tool_left", "tool_right")["min_shaft_distance_mm"]
        .as_f64()
        .unwrap();
    assert!(d0 > 5.0 * margin, "{d0}");
}

#[test]
fn suggest_places_a_misplaced_arm_within_reach_and_the_room_then_plans_ok() {
    let dir = scratch("suggest");
    let task = "{ cone_deg = 10, depth_mm = [40, 100], roll_deg = 15 }";
    let moved = "base = { translation = [-1.5, 0.0, 0.0] }\ntrocar = { point = [0.5529116961407823, 0.0, 0.18404863129118407] }";
    let f = dir.join("room.toml");
    std::fs::write(&f, camera_room(moved, [0.0; 4], task)).unwrap();
    let before = std::fs::read_to_string(&f).unwrap();
    let (code, v, stderr) = plan(&[f.to_str().unwrap(), "--suggest"]);
    println!("{stderr}");
    assert_eq!(code, Some(1), "the room as written fails");
    let s = &v["suggestion"];
    println!("{}", s["diff"].as_str().unwrap());
    assert_eq!(s["verdict"], "ok", "{s}");
    assert_eq!(s["changes"][0]["robot"], "camera_arm");
    assert!(s["diff"].as_str().unwrap().contains("+base = {"), "{s}");
    assert_eq!(
        std::fs::read_to_string(&f).unwrap(),
        before,
        "--suggest alone leaves the file"
    );
    // --write writes it, comments kept; the file then plans ok by itself.
    let out = trocar(&["plan", f.to_str().unwrap(), "--suggest", "--write"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let after = std::fs::read_to_string(&f).unwrap();
    assert!(after.starts_with("# a test room"), "{after}");
    assert_ne!(after, before);
    let (code, v, _) = plan(&[f.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["verdict"], "ok", "{:?}", reasons(&v));
    assert_eq!(robot(&v, "camera_arm")["reachable_fraction"], 1.0);
}

#[test]
fn suggest_moves_a_warning_instrument_arm_to_where_it_plans_ok_keeping_its_trocar() {
    let dir = scratch("suggest-warn");
    // tool_left as the room had it before `trocar plan`: on its trocar,
    // but 0.53 m out at 0.09 m high, its elbow near straight at full
    // insertion.
    let f = room_variant(&dir, "warn.toml", |s| {
        let s = edit(
            &s,
            "initial_joints = [0.000000, 0.412993, 0.000000, 1.067553, 0.000000, 0.130960, 0.000000]\n# The instruments",
            "initial_joints = [0.0, -0.324056, 0.0, 0.548565, 0.0, 0.349021, 0.0]\n# The instruments",
        );
        edit(&s, "[0.5529, 0.8600, 0.2]", "[0.5529, 0.6930, 0.0891]")
    });
    let (code, v, stderr) = plan(&[f.to_str().unwrap(), "--suggest"]);
    println!("{stderr}");
    let left = robot(&v, "tool_left");
    assert_eq!(left["verdict"], "warn", "{:?}", reasons(&v));
    assert!(
        reasons(&v)
            .iter()
            .any(|r| r.starts_with("tool_left: warn: σ_min(N) falls to")),
        "{:?}",
        reasons(&v)
    );
    assert_eq!(code, Some(0));
    let s = &v["suggestion"];
    println!("{}", s["diff"].as_str().unwrap());
    assert_eq!(s["verdict"], "ok", "{s}");
    let changes = s["changes"].as_array().unwrap();
    assert_eq!(changes.len(), 1, "only the arm that warns moves: {s}");
    assert_eq!(changes[0]["robot"], "tool_left");
    // The new joints put the instrument on the same trocar.
    let q: Vec<String> = changes[0]["initial_joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.to_string())
        .collect();
    let out = trocar(&["plan", f.to_str().unwrap(), "--suggest", "--write"]);
    assert!(out.status.success());
    let after = std::fs::read_to_string(&f).unwrap();
    assert!(
        after.contains(&format!("initial_joints = [{}]", q.join(", "))),
        "{after}"
    );
    let (code, v, _) = plan(&[f.to_str().unwrap()]);
    assert_eq!(
        (code, &v["verdict"]),
        (Some(0), &Value::from("ok")),
        "{:?}",
        reasons(&v)
    );
    let start = &robot(&v, "tool_left")["start"];
    assert_eq!(start["at_trocar"], true, "{start}");
    assert!(start["offset_mm"].as_f64().unwrap() < 1.0, "{start}");
}

/// Runs the camera room with `u` and returns the tracker's last tip
/// error (to the commanded pose's tip) and the controller's halted flag.
fn run_to(dir: &Path, i: usize, u: [f64; 4], task: &str) -> (f64, bool) {
    let f = dir.join(format!("run{i}.toml"));
    std::fs::write(&f, camera_room("", u, task)).unwrap();
    let out = trocar(&["run", f.to_str().unwrap(), "--json"]);
    let v: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("run: {e}: {}", String::from_utf8_lossy(&out.stderr)));
    let m = &v["metrics"];
    let t = &m["trocar/plan-camera/tracker/metrics"];
    let c = &m["trocar/plan-camera/camera_controller/metrics"];
    (
        t["tip_error_m"].as_f64().unwrap(),
        c["halted"].as_f64().unwrap() > 0.5,
    )
}

#[test]
fn what_the_plan_calls_reachable_a_run_reaches_and_what_it_does_not_it_does_not() {
    let dir = scratch("agree");
    let task = "{ cone_deg = 20, depth_mm = [20, 100], roll_deg = 30 }";
    let f = dir.join("plan.toml");
    std::fs::write(&f, camera_room("", [0.0; 4], task)).unwrap();
    let (_, v, _) = plan(&[f.to_str().unwrap()]);
    let samples = robot(&v, "camera_arm")["samples"]
        .as_array()
        .unwrap()
        .clone();
    let reached: Vec<&Value> = samples
        .iter()
        .filter(|s| s["reached"] == true && s["tilt_deg"].as_f64().unwrap() > 1.0)
        .collect();
    let missed: Vec<&Value> = samples.iter().filter(|s| s["reached"] == false).collect();
    assert!(
        !reached.is_empty() && !missed.is_empty(),
        "this room has both: {} reached, {} missed",
        reached.len(),
        missed.len()
    );
    // Spread over the list: the first, the middle and the last of each.
    let pick = |v: &[&Value]| vec![v[0].clone(), v[v.len() / 2].clone(), v[v.len() - 1].clone()];
    for (i, (s, expect)) in pick(&reached)
        .into_iter()
        .map(|s| (s, true))
        .chain(pick(&missed).into_iter().map(|s| (s, false)))
        .enumerate()
    {
        let u: Vec<f64> = s["u"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let (d, halted) = run_to(&dir, i, [u[0], u[1], u[2], u[3]], task);
        println!(
            "tilt {:.1}° az {:.0}° depth {:.0} mm roll {:.0}°: plan {}, run ends {:.3} mm from it{}",
            s["tilt_deg"].as_f64().unwrap(),
            s["azimuth_deg"].as_f64().unwrap(),
            s["depth_mm"].as_f64().unwrap(),
            s["roll_deg"].as_f64().unwrap(),
            if expect { "reached" } else { "missed" },
            d * 1e3,
            if halted { ", halted" } else { "" }
        );
        if expect {
            assert!(
                d < 1e-3 && !halted,
                "plan reached, run: {d} m, halted {halted}"
            );
        } else {
            assert!(d > 1e-3, "plan missed, run reached it: {d} m");
        }
    }
}

#[test]
fn a_plan_table_with_a_bad_value_is_refused_with_its_line() {
    let dir = scratch("bad");
    let f = dir.join("bad.toml");
    std::fs::write(
        &f,
        camera_room("", [0.0; 4], "{ cone_deg = 95, depth_mm = [50, 10] }"),
    )
    .unwrap();
    let out = trocar(&["plan", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(err.contains("plan.cone_deg = 95: give 0 … 80"), "{err}");
    assert!(err.contains("nearest depth comes first"), "{err}");
    assert!(
        err.contains("bad.toml:14:"),
        "the line of the robot's plan table: {err}"
    );
    assert!(out.stdout.is_empty());
}
