//! The three-arm operating room (`workspaces/or-three-arms.toml`): the
//! instruments move in the endoscope image, the shaft distance check holds
//! the arms before their shafts come closer than the margin (measured here
//! independently from the logged joint states), and the distributed variant
//! — console, controllers and each robot in its own process — gives the
//! same per-arm results. Each test prints its figures. They run one at a
//! time: the single-process runs take both cores, and the distributed one's
//! five wall-clock processes starved by them hold on stale commands (the
//! supervisor doing its job, not what is measured here).
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};

use trocar_control::geometry::segment_distance;
use trocar_control::rcm::rcm_error;
use trocar_integration_tests::nodes::serial;
use trocar_integration_tests::plugins::{built_plugins_dir, free_port, temp_dir, write_workspace};
use trocar_integration_tests::repo_root;
use trocar_kinematics::SerialChain;
use trocar_msg::{JointState, Message};
use trocar_runtime::safety::{State, shaft_of};
use trocar_runtime::{RunOptions, RunReport, Workspace, check, prepare};

const ARMS: [&str; 3] = ["camera_arm", "tool_left", "tool_right"];
const MARGIN: f64 = 0.010;
const SHAFT: f64 = 0.30;

fn workspace_text() -> String {
    std::fs::read_to_string(repo_root().join("workspaces/or-three-arms.toml"))
        .unwrap()
        .replace("\"robots/", "\"@ROBOTS@/")
}

/// Every robot's chain in the room, and its trocar (the registered point,
/// else the effector at its initial joints).
fn chains(ws: &Workspace) -> BTreeMap<String, (SerialChain, [f64; 3])> {
    ws.robots
        .iter()
        .map(|r| {
            let c = trocar_kinematics::load_robot_in_room(
                &r.model,
                r.base_link.as_deref(),
                r.tip_link.as_deref(),
                r.base.as_ref(),
            )
            .unwrap();
            let p = trocar_kinematics::registered_trocar(r.trocar.as_ref())
                .unwrap()
                .map_or_else(
                    || c.fkm(&r.initial_joints).unwrap().translation(),
                    |t| t.point,
                );
            (r.name.clone(), (c, p))
        })
        .collect()
}

fn run(text: &str, tag: &str) -> (RunReport, Workspace) {
    let _ = built_plugins_dir();
    let dir = temp_dir(tag);
    let file = write_workspace(&dir, "or.toml", text);
    let ws = Workspace::load(&file).unwrap_or_else(|p| panic!("{p}"));
    let prepared = prepare(
        check(ws.clone()).unwrap_or_else(|p| panic!("{p}")),
        &dir.join("run"),
    )
    .unwrap();
    let mut o = RunOptions::new(dir.join("run"));
    o.record = true;
    let r = prepared.run(&o, |_| {});
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    (r, ws)
}

/// Per cycle (time ns): each arm's joint positions.
fn states(r: &RunReport) -> BTreeMap<u64, BTreeMap<String, Vec<f64>>> {
    let mut out: BTreeMap<u64, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
    for (k, t, b) in &r.recorded {
        for (arm, driver) in ARMS
            .iter()
            .zip(["camera_driver", "left_driver", "right_driver"])
        {
            if k.ends_with(&format!("/{driver}/joint_state")) {
                out.entry(*t)
                    .or_default()
                    .insert((*arm).to_string(), JointState::decode(b).unwrap().position);
            }
        }
    }
    out
}

struct Summary {
    min_distance: f64,
    pair: String,
    rcm_max: BTreeMap<String, f64>,
}

fn summarize(ws: &Workspace, s: &BTreeMap<u64, BTreeMap<String, Vec<f64>>>) -> Summary {
    let c = chains(ws);
    let mut min_distance = f64::INFINITY;
    let mut pair = String::new();
    let mut rcm_max: BTreeMap<String, f64> = BTreeMap::new();
    for arms in s.values() {
        for (name, q) in arms {
            let (chain, p) = &c[name];
            let e = rcm_error(&chain.fkm(q).unwrap(), *p);
            let m = rcm_max.entry(name.clone()).or_default();
            *m = m.max(e);
        }
        for (i, a) in ARMS.iter().enumerate() {
            for b in &ARMS[i + 1..] {
                let (Some(qa), Some(qb)) = (arms.get(*a), arms.get(*b)) else {
                    continue;
                };
                let sa = shaft_of(&c[*a].0, qa, SHAFT).unwrap();
                let sb = shaft_of(&c[*b].0, qb, SHAFT).unwrap();
                let d = segment_distance(&sa, &sb).0;
                if d < min_distance {
                    min_distance = d;
                    pair = format!("{a}–{b}");
                }
            }
        }
    }
    Summary {
        min_distance,
        pair,
        rcm_max,
    }
}

/// The scripted handover brings the instrument tips toward each other: both
/// arms are held before their shafts come closer than the 10 mm margin
/// (minimum measured from the logged states ≥ 10 mm), every arm keeps its
/// RCM, and without the check the same motion does bring the shafts closer.
#[test]
fn the_handover_holds_both_arms_before_the_shafts_come_too_close() {
    let _serial = serial();
    let (r, ws) = run(&workspace_text(), "or3-guarded");
    let s = summarize(&ws, &states(&r));
    for a in &r.safety {
        let hold = a
            .transitions
            .iter()
            .find(|t| t.to == State::Hold)
            .map(|t| (t.time_ns as f64 * 1e-9, t.reason.clone()));
        println!(
            "or_three_arms arm={} rcm_error_max_mm={:.3} final={} hold={hold:?}",
            a.robot,
            s.rcm_max[&a.robot] * 1e3,
            a.state.name()
        );
    }
    println!(
        "or_three_arms min_shaft_distance_mm={:.3} between={} margin_mm=10",
        s.min_distance * 1e3,
        s.pair
    );
    assert!(
        s.min_distance >= MARGIN - 1e-9,
        "{} mm",
        s.min_distance * 1e3
    );
    for tool in ["tool_left", "tool_right"] {
        let a = r.safety.iter().find(|a| a.robot == tool).unwrap();
        assert_eq!(a.state, State::Hold, "{tool}");
        assert!(
            a.transitions
                .iter()
                .any(|t| t.reason.contains("shaft would come within")),
            "{:?}",
            a.transitions
        );
    }
    for (arm, e) in &s.rcm_max {
        assert!(*e < 1e-3, "{arm}: RCM error {e}");
    }
    // The gripper reaches the driver through the supervisor: the left hand
    // opens it from 3 s to 9 s, and from the arm's HOLD on the jaw stands.
    let timed: Vec<(u64, f64)> = r
        .recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("/left_driver/gripper_state"))
        .map(|(_, t, b)| (*t, trocar_msg::GripperState::decode(b).unwrap().opening))
        .collect();
    let jaw: Vec<f64> = timed.iter().map(|(_, o)| *o).collect();
    let left_hold = r
        .safety
        .iter()
        .find(|a| a.robot == "tool_left")
        .and_then(|a| a.transitions.iter().find(|t| t.to == State::Hold))
        .map(|t| t.time_ns)
        .unwrap();
    let at_hold = timed
        .iter()
        .find(|(t, _)| *t >= left_hold + 10_000_000)
        .unwrap()
        .1;
    let moved_after_hold = timed
        .iter()
        .filter(|(t, _)| *t >= left_hold + 10_000_000)
        .map(|(_, o)| (o - at_hold).abs())
        .fold(0.0, f64::max);
    let fastest = jaw
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max);
    println!(
        "or_three_arms gripper final={:.3} samples={} fastest_step={fastest:.4} (limit 0.02 per cycle) hold_at={:.2} s jaw_motion_after_hold={moved_after_hold:e}",
        jaw.last().unwrap(),
        jaw.len(),
        left_hold as f64 * 1e-9
    );
    assert!(*jaw.last().unwrap() > 0.1, "the jaw opened while engaged");
    assert_eq!(
        moved_after_hold, 0.0,
        "the jaw stands in HOLD, like the joints"
    );
    assert!(fastest <= 2.0 / 100.0 + 1e-12);
    // The plots of the run: per-arm RCM and tip errors, shaft distances.
    let log = trocar_experiments::report::read_log(&r.run_dir.join("run.mcap")).unwrap();
    let files = trocar_experiments::report::write_report(&log, &r.run_dir.join("report")).unwrap();
    for want in ["rcm-and-tracking-error.png", "shaft-distances.png"] {
        assert!(
            files.iter().any(|f| f.ends_with(want)),
            "{want} in {files:?}"
        );
    }

    // The same motion without the check.
    // (Both instrument arms start with these joints; the edit must find
    // them, or this would run the checked room again.)
    let tools_start =
        "initial_joints = [0.000000, 0.412993, 0.000000, 1.067553, 0.000000, 0.130960, 0.000000]";
    let text = workspace_text();
    assert_eq!(
        text.matches(tools_start).count(),
        2,
        "the tools' start joints"
    );
    let open = text.replace(
        tools_start,
        &format!("{tools_start}\nsafety = {{ shaft_margin_mm = 0 }}"),
    );
    let (r2, ws2) = run(&open, "or3-open");
    let s2 = summarize(&ws2, &states(&r2));
    println!(
        "or_three_arms without_check min_shaft_distance_mm={:.3} between={}",
        s2.min_distance * 1e3,
        s2.pair
    );
    assert!(
        s2.min_distance < MARGIN,
        "the scenario must need the check: {}",
        s2.min_distance
    );
}

/// The surgeon's hands move the instrument tips in the camera image: the
/// left hand moving left (device −y) moves the left tip left in the image
/// (camera frame −x), the right hand right → right tip +x.
#[test]
fn the_instruments_move_in_the_image_frame() {
    let _serial = serial();
    let (r, ws) = run(&workspace_text(), "or3-image");
    let s = states(&r);
    let c = chains(&ws);
    let at = |t: u64| s.range(t..).next().unwrap().1;
    let (a, b) = (at(3_000_000_000), at(6_000_000_000));
    let cam = c["camera_arm"].0.fkm(&b["camera_arm"]).unwrap();
    for (tool, sign) in [("tool_left", -1.0), ("tool_right", 1.0)] {
        let chain = &c[tool].0;
        let p0 = chain.fkm(&a[tool]).unwrap().translation();
        let p1 = chain.fkm(&b[tool]).unwrap().translation();
        let d = cam
            .rotation()
            .conjugate()
            .rotate([p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]]);
        println!(
            "or_three_arms image_motion tool={tool} d_image_mm=[{:.2}, {:.2}, {:.2}]",
            d[0] * 1e3,
            d[1] * 1e3,
            d[2] * 1e3
        );
        assert!(sign * d[0] > 0.02, "{tool}: {d:?}");
        assert!(
            d[0].abs() > 3.0 * d[1].abs(),
            "{tool}: mostly sideways in the image: {d:?}"
        );
    }
}

/// The distributed variant: console, controllers, and each robot (camera,
/// left, right) in its own process on Zenoh give the per-arm results of the
/// single process: both tools held by the shaft check, the same minimum
/// shaft distance and RCM errors within the stated tolerance. Secure, as
/// the docs start it: credentials of `trocar secure init`, mutual TLS, and
/// the access control generated from the room's graph.
#[test]
fn the_distributed_room_gives_the_single_process_results() {
    let _serial = serial();
    let trocar: PathBuf = built_plugins_dir().join("trocar");
    let dir = temp_dir("or3-dist");
    let file = write_workspace(&dir, "or.toml", &workspace_text());
    let (single, ws) = run(&workspace_text(), "or3-dist-single");
    let reference = summarize(&ws, &states(&single));
    let creds = dir.join("creds");
    let init = Command::new(&trocar)
        .args(["secure", "init"])
        .arg(&file)
        .arg("--out")
        .arg(&creds)
        .output()
        .unwrap();
    assert!(
        init.status.success(),
        "{}",
        String::from_utf8_lossy(&init.stderr)
    );
    let nodes = ["camera", "left", "right", "controllers", "console"];
    let ports: Vec<u16> = nodes.iter().map(|_| free_port()).collect();
    let mut children: Vec<(String, Child)> = Vec::new();
    for (i, n) in nodes.iter().enumerate() {
        let mut c = Command::new(&trocar);
        c.arg("run")
            .arg(&file)
            .args(["--bus", "zenoh", "-q", "--node", n, "--secure"])
            .arg(&creds)
            .arg("--listen");
        c.arg(format!("quic/127.0.0.1:{}", ports[i]));
        for p in &ports[..i] {
            c.arg("--connect").arg(format!("quic/127.0.0.1:{p}"));
        }
        c.arg("--runs-dir").arg(dir.join(n));
        let out = std::fs::File::create(dir.join(format!("{n}.out"))).unwrap();
        c.stdout(out.try_clone().unwrap()).stderr(out);
        children.push(((*n).to_string(), c.spawn().unwrap()));
    }
    let mut outs = BTreeMap::new();
    for (n, mut c) in children {
        let ok = c.wait().unwrap().success();
        let out = std::fs::read_to_string(dir.join(format!("{n}.out"))).unwrap();
        assert!(ok, "{n} failed:\n{out}");
        outs.insert(n, out);
    }
    // The console's logger has every arm's states (over Zenoh).
    let run_dir = std::fs::read_dir(dir.join("console"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mut s: BTreeMap<u64, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
    for (arm, driver) in ARMS
        .iter()
        .zip(["camera_driver", "left_driver", "right_driver"])
    {
        let text =
            std::fs::read_to_string(run_dir.join(format!("{driver}.joint_state.csv"))).unwrap();
        for line in text.lines().skip(1) {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let t = (v[0] * 1e9).round() as u64;
            s.entry(t)
                .or_default()
                .insert((*arm).to_string(), v[1..8].to_vec());
        }
    }
    let got = summarize(&ws, &s);
    for tool in ["left", "right"] {
        assert!(
            outs[tool].contains("HOLD at the end"),
            "{tool}:\n{}",
            outs[tool]
        );
        assert!(
            outs[tool].contains("shaft would come within"),
            "{tool}:\n{}",
            outs[tool]
        );
    }
    let d_min = (got.min_distance - reference.min_distance).abs();
    let d_rcm = ARMS
        .iter()
        .map(|a| (got.rcm_max[*a] - reference.rcm_max[*a]).abs())
        .fold(0.0, f64::max);
    let per_arm: Vec<String> = ARMS
        .iter()
        .map(|a| {
            format!(
                "{a}: {:.3}/{:.3}",
                got.rcm_max[*a] * 1e3,
                reference.rcm_max[*a] * 1e3
            )
        })
        .collect();
    // Across processes the nodes start a cycle or two apart, which shifts
    // the instruments' insertion transients against the camera's: the
    // per-arm results agree within these tolerances, not bit for bit.
    println!(
        "or_three_arms distributed processes=5 min_shaft_distance_mm={:.3} (single {:.3}) rcm_max_mm distributed/single [{}] tolerance: distance 1 mm, rcm 0.75 mm",
        got.min_distance * 1e3,
        reference.min_distance * 1e3,
        per_arm.join(", ")
    );
    assert!(got.min_distance >= MARGIN - 1e-9);
    assert!(d_min < 1e-3, "{d_min}");
    // A feedback delay of one cycle between an instrument's controller and
    // its driver (separate processes) can double the insertion transient's
    // RCM error (0.47 → 0.97 mm seen): the per-arm RCM maxima agree within
    // 0.75 mm and stay below 1.5 mm, well inside the 2 mm bound.
    assert!(d_rcm < 7.5e-4, "{d_rcm}");
    assert!(got.rcm_max.values().all(|e| *e < 1.5e-3));
    let _ = Path::new(&run_dir);
}

/// The room with the surgeon's devices (`or-three-arms-omega7.toml`): the
/// camera from the joystick recording, each instrument from an Omega 7 —
/// here the SDK double, whose device 1 mirrors device 0's hand left–right:
/// the two tips move to opposite sides of the image, every arm keeps its
/// RCM, and nothing faults.
#[test]
fn the_omega7_room_moves_both_instruments_in_the_image() {
    let _serial = serial();
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("workspaces/or-three-arms-omega7.toml"))
        .unwrap()
        .replace("\"robots/", "\"@ROBOTS@/")
        .replace(
            "\"recordings/",
            &format!("\"{}/workspaces/recordings/", root.display()),
        )
        .replace(
            "\"../target/release/libdhd.so\"",
            &format!("\"{}\"", built_plugins_dir().join("libdhd.so").display()),
        );
    let (r, ws) = run(&text, "or3-omega7");
    let s = states(&r);
    let c = chains(&ws);
    // From the end of the insertion (the demo hands start moving at 1 s).
    let first = s.range(1_000_000_000..).next().unwrap().1;
    let last = s.values().last().unwrap();
    let cam = c["camera_arm"].0.fkm(&last["camera_arm"]).unwrap();
    let mut sides = Vec::new();
    for tool in ["tool_left", "tool_right"] {
        let chain = &c[tool].0;
        let p0 = chain.fkm(&first[tool]).unwrap().translation();
        let p1 = chain.fkm(&last[tool]).unwrap().translation();
        let d = cam
            .rotation()
            .conjugate()
            .rotate([p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]]);
        println!(
            "or_three_arms_omega7 tool={tool} d_image_mm=[{:.2}, {:.2}, {:.2}]",
            d[0] * 1e3,
            d[1] * 1e3,
            d[2] * 1e3
        );
        sides.push(d[0]);
    }
    let sum = summarize(&ws, &s);
    println!(
        "or_three_arms_omega7 rcm_error_max_mm={:?} min_shaft_distance_mm={:.2}",
        sum.rcm_max.values().map(|e| e * 1e3).collect::<Vec<_>>(),
        sum.min_distance * 1e3
    );
    assert!(
        sides[0] * sides[1] < 0.0,
        "mirrored hands, opposite sides: {sides:?}"
    );
    assert!(sides.iter().all(|x| x.abs() > 1e-3), "{sides:?}");
    assert!(sum.rcm_max.values().all(|e| *e < 1e-3));
    assert!(sum.min_distance >= MARGIN);
}

/// The tool controller takes a registered trocar as its RCM too: with
/// `tool_left`'s registered 1.5 mm along its shaft from where it starts,
/// the arm keeps the RCM error about that point that it keeps about the
/// start pose without one — where pivoting about the start would leave it
/// as soon as the shaft tilts.
#[test]
fn the_tool_controller_pivots_about_the_registered_trocar() {
    let _serial = serial();
    let text = workspace_text();
    let (r0, ws0) = run(&text, "or3-trocar-start");
    let c = chains(&ws0);
    let (chain, start) = &c["tool_left"];
    let q0 = &ws0
        .robots
        .iter()
        .find(|r| r.name == "tool_left")
        .unwrap()
        .initial_joints;
    let h = chain.fkm(q0).unwrap().to_homogeneous();
    let p: [f64; 3] = std::array::from_fn(|r| h[(r, 3)] + 0.0015 * h[(r, 2)]);
    let name = "name = \"tool_left\"\n";
    assert!(text.contains(name));
    let registered = text.replacen(
        name,
        &format!(
            "{name}trocar = {{ point = [{}, {}, {}] }}\n",
            p[0], p[1], p[2]
        ),
        1,
    );
    let (r1, ws1) = run(&registered, "or3-trocar-registered");
    let e_start = summarize(&ws0, &states(&r0)).rcm_max["tool_left"];
    let e_registered = summarize(&ws1, &states(&r1)).rcm_max["tool_left"];
    let e_ignored = states(&r0)
        .values()
        .filter_map(|a| a.get("tool_left"))
        .map(|q| rcm_error(&chain.fkm(q).unwrap(), p))
        .fold(0.0, f64::max);
    println!(
        "tool_registered rcm_error_max_mm: start_pose={:.4} registered={:.4} (about the registered point had it been ignored: {:.4}); start {start:?}",
        e_start * 1e3,
        e_registered * 1e3,
        e_ignored * 1e3
    );
    assert!(
        (e_registered - e_start).abs() < 5e-5,
        "{e_registered} vs {e_start}"
    );
    assert!(
        e_ignored > e_registered + 1e-4,
        "the test tells them apart: {e_ignored}"
    );
}
