//! `driver-mujoco` against MuJoCo's own Python bindings (PyPI `mujoco`):
//! the exported model has the robot's joints and limits there; MuJoCo in
//! Python, fed the run's logged supervised commands, reproduces the logged
//! joint states; the §3.3 task completes on MuJoCo with its RCM error and
//! wall force printed next to the kinematic twin's; a force above the limit
//! holds the robot; without the library the driver says how to install it.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::json;
use trocar_integration_tests::plugins::{built_plugins_dir, run_workspace, temp_dir};
use trocar_integration_tests::{repo_root, run_python};
use trocar_runtime::RunReport;
use trocar_runtime::safety::State;

/// The MuJoCo workspace's text, its robot file made absolute, with `edit`.
fn workspace(dir: &Path, name: &str, edit: impl FnOnce(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera-mujoco.toml"))
        .expect("the MuJoCo workspace");
    let robots = repo_root().join("workspaces/robots");
    let text = text.replace(
        "model = \"robots/",
        &format!("model = \"{}/", robots.display()),
    );
    let p = dir.join(name);
    std::fs::write(&p, edit(text)).expect("write workspace");
    p
}

/// `a` replaced by `b` in `text`, which must hold `a`.
fn edit(text: &str, a: &str, b: &str) -> String {
    assert!(text.contains(a), "the workspace no longer holds {a:?}");
    text.replacen(a, b, 1)
}

fn metric(r: &RunReport, key_end: &str, name: &str) -> f64 {
    r.metrics
        .iter()
        .find(|(k, _)| k.ends_with(key_end))
        .and_then(|(_, v)| v.iter().find(|(n, _)| n == name))
        .map(|(_, v)| *v)
        .unwrap_or_else(|| panic!("no {name} on …{key_end}: {:#?}", r.metrics.keys()))
}

/// The §3.3 task on MuJoCo completes: the camera reaches its target, the
/// shaft stays at the trocar, the wall feels a small force; and MuJoCo's
/// Python bindings, replaying the logged supervised commands on the run's
/// own model file, reproduce every logged joint state.
#[test]
fn the_main_task_on_mujoco_completes_and_python_mujoco_reproduces_it() {
    let _ = built_plugins_dir();
    let dir = temp_dir("mujoco-task");
    let ws = workspace(&dir, "ws.toml", |t| t);
    let r = run_workspace(&ws, &dir.join("run"), None);
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    let sup = &r.safety[0];
    assert_eq!(sup.state, State::Engaged, "{:#?}", sup.transitions);
    let tip = metric(&r, "tracker/metrics", "tip_error_m");
    let rcm_max = metric(&r, "tracker/metrics", "rcm_error_max_m");
    let rcm_rms = metric(&r, "tracker/metrics", "rcm_error_rms_m");
    let force_max = metric(&r, "tracker/metrics", "trocar_force_max_n");
    let force_rms = metric(&r, "tracker/metrics", "trocar_force_rms_n");
    let shift = metric(&r, "camera_arm_driver/wall", "trocar_displacement_max_m");

    // The kinematic twin: the same loop on driver-sim.
    let twin_ws = workspace(&dir, "twin.toml", |t| {
        let t = edit(&t, "plugin = \"driver-mujoco\"", "plugin = \"driver-sim\"");
        let t = edit(
            &t,
            "[instances.config]\ntimestep = 0.001                   # 10 physics steps per control cycle\nwall_stiffness = 1000.0            # N/m (docs/physics.md)\nwall_damping = 5.0                 # N·s/m\n",
            "",
        );
        let t = edit(
            &t,
            "[[bindings]]\nfrom = \"camera_arm_driver/wall\"    # the force on the abdominal wall\nto = \"logger/in7\"\n",
            "",
        );
        edit(
            &t,
            "[[bindings]]\nfrom = \"camera_arm_driver/wall\"    # the tracker reports its maximum and RMS\nto = \"tracker/wall\"\n",
            "",
        )
    });
    let twin = run_workspace(&twin_ws, &dir.join("twin"), None);
    assert!(twin.faults.is_empty(), "{:?}", twin.faults);
    let twin_tip = metric(&twin, "tracker/metrics", "tip_error_m");
    let twin_rcm_max = metric(&twin, "tracker/metrics", "rcm_error_max_m");
    let twin_rcm_rms = metric(&twin, "tracker/metrics", "rcm_error_rms_m");
    println!(
        "§3.3 task, 10 s at 100 Hz: final tip error {:.3} mm on MuJoCo vs {:.6} mm kinematic; RCM error max {:.3} / rms {:.3} mm vs {:.3} / {:.3} mm; wall force max {:.4} N, rms {:.4} N; wall displaced at most {:.3} mm",
        tip * 1e3,
        twin_tip * 1e3,
        rcm_max * 1e3,
        rcm_rms * 1e3,
        twin_rcm_max * 1e3,
        twin_rcm_rms * 1e3,
        force_max,
        force_rms,
        shift * 1e3
    );
    assert!(tip < 1e-3, "the camera did not reach its target: {tip} m");
    assert!(twin_tip < 1e-6, "the twin did not: {twin_tip} m");
    assert!(rcm_max < 1e-3, "the shaft left the trocar: {rcm_max} m");
    // Physics lags the kinematic twin: its RCM error is larger, never zero.
    assert!(rcm_max > twin_rcm_max, "{rcm_max} vs {twin_rcm_max}");
    // The wall feels the shaft's deviation: k·d for d of the RCM error's
    // size (500 N/m × 0.1 mm = 0.05 N), and not more than k × the worst.
    assert!(
        force_max > 0.0 && force_max < 500.0 * 2.0 * rcm_max + 0.05,
        "{force_max} N"
    );
    assert!(
        shift > 0.3 * rcm_max && shift < 3.0 * rcm_max,
        "{shift} vs {rcm_max}"
    );

    // The same run in MuJoCo's Python bindings.
    let run_dir = r.run_dir.clone();
    let reply = run_python(
        "mujoco_resim.py",
        &json!({
            "models": [run_dir.join("camera_arm_driver.mjcf.xml")],
            "run": run_dir,
            "driver": "camera_arm_driver",
            "commands": "supervisor.camera_arm_joint_command.csv",
            "substeps": 10,
            "dof": 7,
        }),
    );
    let re = &reply["resim"];
    let (wq, wv) = (
        re["worst_position"].as_f64().unwrap(),
        re["worst_velocity"].as_f64().unwrap(),
    );
    println!(
        "Python MuJoCo {} re-simulated {} cycles ({} commands): worst joint position difference {wq:e} rad, velocity {wv:e} rad/s",
        re["mujoco"], re["cycles"], re["commands"]
    );
    assert_eq!(re["cycles"].as_u64(), Some(1000));
    assert!(re["commands"].as_u64().unwrap() > 900, "{re}");
    assert!(wq <= 1e-9 && wv <= 1e-9, "{re}");
}

/// `trocar mjcf` writes a model MuJoCo's Python bindings load with the
/// robot's joints, in order, with its limits, the shaft slide and the
/// wall's two springs after them, one position actuator per joint and the
/// keyframe `initial`.
#[test]
fn the_exported_model_loads_in_python_mujoco_with_the_same_joints_and_limits() {
    let dir = temp_dir("mujoco-export");
    let trocar = built_plugins_dir().join("trocar");
    let mut models = Vec::new();
    let mut chains = Vec::new();
    for (robot, q) in [
        ("schunk-lwa3-endoscope.toml", "0,0.75,0,0.75,0,1.5,0"),
        ("franka-panda-urdf.toml", "0,-0.3,0,-2.0,0,1.8,0.8"),
    ] {
        let file = repo_root().join("workspaces/robots").join(robot);
        let out = dir.join(format!("{robot}.xml"));
        let st = Command::new(&trocar)
            .args(["mjcf", "--robot"])
            .arg(&file)
            .args(["--q", q, "-o"])
            .arg(&out)
            .status()
            .expect("trocar runs");
        assert!(st.success(), "trocar mjcf {robot}");
        // Not overwritten without --force.
        let again = Command::new(&trocar)
            .args(["mjcf", "--robot"])
            .arg(&file)
            .arg("-o")
            .arg(&out)
            .output()
            .expect("trocar runs");
        assert!(!again.status.success());
        assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
        models.push(out);
        chains.push(trocar_kinematics::load_robot(&file, None, None).unwrap());
    }
    let reply = run_python("mujoco_resim.py", &json!({ "models": models }));
    for (m, chain) in reply["models"].as_array().unwrap().iter().zip(&chains) {
        let joints = m["joints"].as_array().unwrap();
        let n = chain.dof();
        assert_eq!(joints.len(), n + 3, "{m}");
        for (j, ours) in joints.iter().zip(chain.joints()) {
            assert_eq!(j["name"].as_str(), Some(ours.name.as_str()));
            // mjJNT_HINGE = 3, mjJNT_SLIDE = 2.
            let kind = match ours.kind {
                trocar_kinematics::JointKind::Revolute => 3,
                trocar_kinematics::JointKind::Prismatic => 2,
            };
            assert_eq!(j["type"].as_i64(), Some(kind), "{}", ours.name);
            assert_eq!(j["limited"].as_bool(), Some(true), "{}", ours.name);
            let range = trocar_integration_tests::floats(&j["range"]);
            assert_eq!(
                range,
                vec![ours.limits.lower, ours.limits.upper],
                "{}",
                ours.name
            );
        }
        let extra: Vec<&str> = joints[n..]
            .iter()
            .map(|j| j["name"].as_str().unwrap())
            .collect();
        assert_eq!(
            extra,
            ["trocar_shaft_slide", "trocar_wall_x", "trocar_wall_y"]
        );
        assert_eq!(m["nu"].as_u64(), Some(n as u64));
        assert_eq!(m["keys"], json!(["initial"]));
        assert_eq!(m["timestep"].as_f64(), Some(0.001));
    }
}

/// A force on the wall above `max_trocar_force_n` puts the robot in HOLD,
/// saying why, and it stands from then on.
#[test]
fn a_wall_force_above_the_limit_holds_the_robot() {
    let _ = built_plugins_dir();
    let dir = temp_dir("mujoco-force");
    // The main task peaks at about 0.1 N: a 0.03 N limit is passed early.
    let ws = workspace(&dir, "ws.toml", |t| {
        edit(
            &t,
            "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n",
            "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n[robots.safety]\nmax_trocar_force_n = 0.03\n",
        )
    });
    let r = run_workspace(&ws, &dir.join("run"), Some(2.0));
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    let sup = &r.safety[0];
    assert_eq!(sup.state, State::Hold, "{:#?}", sup.transitions);
    let hold = sup
        .transitions
        .iter()
        .find(|t| t.to == State::Hold)
        .unwrap();
    assert!(
        hold.reason.contains("abdominal wall") && hold.reason.contains("0.03 N limit"),
        "{}",
        hold.reason
    );
    let seen = metric(&r, "supervisor/camera_arm_state", "trocar_force_max_n");
    println!(
        "HOLD at t = {:.2} s: {}; largest force the supervisor saw {seen:.4} N; {} commands forwarded",
        hold.time_ns as f64 * 1e-9,
        hold.reason,
        sup.counts.forwarded
    );
    assert!(seen > 0.03, "{seen}");
    // Held early: the 2 s run forwards only the commands before the hold.
    assert!(sup.counts.forwarded < 100, "{:?}", sup.counts);
}

/// Without MuJoCo's library the driver fails `create` and says how to
/// install it; nothing runs.
#[test]
fn without_the_library_the_driver_says_how_to_install_it() {
    let _ = built_plugins_dir();
    let dir = temp_dir("mujoco-missing");
    let mut cases = vec![(
        "library = \"/nonexistent/libmujoco.so.4\"\n",
        "/nonexistent/libmujoco.so.4: library: no such file",
    )];
    // With TROCAR_MUJOCO_LIB set, the environment's library wins over the
    // Python lookup; the case below is then not this machine's to test.
    if std::env::var_os(trocar_mujoco::LIBRARY_ENV).is_none() {
        cases.push((
            "python = \"/nonexistent/python3\"\n",
            "has no mujoco package",
        ));
    }
    for (i, (line, says)) in cases.into_iter().enumerate() {
        let ws = workspace(&dir, &format!("ws{i}.toml"), |t| {
            edit(&t, "timestep = 0.001 ", &format!("{line}timestep = 0.001 "))
        });
        let ws = trocar_runtime::Workspace::load(&ws).unwrap_or_else(|p| panic!("{p}"));
        let checked = trocar_runtime::check(ws).unwrap_or_else(|p| panic!("{p}"));
        let Err(err) = trocar_runtime::prepare(checked, &dir.join(format!("run{i}"))) else {
            panic!("create succeeded with {line}");
        };
        let err = err.to_string();
        assert!(err.contains(says), "{err}");
        assert!(err.contains("pip install mujoco"), "{err}");
        assert!(err.contains("camera_arm_driver"), "{err}");
    }
}

/// The surgeon, on another node, played back from a whole run; with
/// `attack`, forged wall forces on the driver's `wall` key (and its
/// previous-cycle copy) every cycle: a huge one, none, NaN.
struct Surgeon {
    script: std::collections::BTreeMap<u64, Vec<(String, Vec<u8>)>>,
    cycle: u64,
    seq: u64,
    attack: bool,
}

const DT_NS: u64 = 10_000_000;
const T0_NS: u64 = 10_000_000_000;

impl trocar_runtime::distributed::Remote for Surgeon {
    fn publish(&mut self, _: &str, _: &[u8], _: &[u8]) {}
    fn poll(&mut self, out: &mut Vec<trocar_runtime::distributed::Incoming>) {
        use trocar_msg::{Envelope, Message, Metrics};
        use trocar_runtime::distributed::Incoming;
        let t = self.cycle * DT_NS;
        let now = T0_NS + t;
        if self.attack {
            let wall = "trocar/lwa3-camera-mujoco/camera_arm_driver/wall";
            for force in [1e6, 0.0, f64::NAN] {
                let m = Metrics {
                    time_ns: now,
                    values: vec![("trocar_force_n".into(), force)],
                };
                for key in [wall.to_string(), format!("{wall}#previous")] {
                    out.push(Incoming {
                        key,
                        bytes: m.encode(),
                        envelope: None,
                    });
                }
            }
        }
        for (k, b) in self.script.remove(&t).unwrap_or_default() {
            self.seq += 1;
            let e = Envelope {
                node: "console".into(),
                instance: "surgeon".into(),
                epoch_ns: T0_NS,
                seq: self.seq,
                sent_ns: now,
            };
            out.push(Incoming {
                key: k,
                bytes: b,
                envelope: Some(e.encode()),
            });
        }
        self.cycle += 1;
    }
    fn liveliness(&mut self, _: &mut Vec<(String, bool)>) {}
    fn now_ns(&self) -> u64 {
        T0_NS + self.cycle * DT_NS
    }
}

/// Attack on the force watch: wall forces forged from the network on the
/// driver's own key neither hold the robot (1e6 N, NaN) nor hide the real
/// force (0 N): with a 0.03 N limit the robot moves exactly as without the
/// attacker and holds in the same cycle, for the same reason.
#[test]
fn forged_wall_forces_from_the_network_neither_hold_nor_hide() {
    use trocar_runtime::distributed::plan;
    use trocar_runtime::{RunOptions, Workspace, check, prepare, prepare_node};
    let _ = built_plugins_dir();
    let dir = temp_dir("mujoco-attack");
    let text = |dir: &Path| {
        workspace(dir, "ws.toml", |t| {
            let t = edit(
                &t,
                "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n",
                "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n[robots.safety]\nmax_trocar_force_n = 0.03\n",
            );
            // Every instance on the robot's node but the surgeon.
            let t = edit(
                &t,
                "plugin = \"input-script\"\n",
                "plugin = \"input-script\"\nnode = \"console\"\n",
            );
            t.replace(
                "\nrobot = \"camera_arm\"\n",
                "\nrobot = \"camera_arm\"\nnode = \"arm\"\n",
            )
        })
    };
    let duration = 1.0;
    let ws = text(&dir);
    let checked = check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}"));
    let mut o = RunOptions::new(dir.join("whole"));
    o.duration_s = Some(duration);
    o.record = true;
    let whole = prepare(checked, &dir.join("whole"))
        .unwrap()
        .run(&o, |_| {});
    let mut script = std::collections::BTreeMap::<u64, Vec<(String, Vec<u8>)>>::new();
    for (k, t, b) in &whole.recorded {
        if k.starts_with("trocar/lwa3-camera-mujoco/surgeon/") {
            script.entry(*t).or_default().push((k.clone(), b.clone()));
        }
    }
    let node_run = |tag: &str, attack: bool| {
        let d = temp_dir(tag);
        let ws = text(&d);
        let checked = check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}"));
        let p = plan(&checked, &["arm".to_string()]).unwrap();
        let mut prepared = prepare_node(checked, &d.join("run"), &p).unwrap();
        prepared.attach(Box::new(Surgeon {
            script: script.clone(),
            cycle: 0,
            seq: 0,
            attack,
        }));
        let mut o = RunOptions::new(d.join("run"));
        o.duration_s = Some(duration);
        o.record = true;
        prepared.run(&o, |_| {})
    };
    let quiet = node_run("mujoco-attack-quiet", false);
    let attacked = node_run("mujoco-attack-forged", true);
    let states = |r: &RunReport| -> Vec<Vec<u8>> {
        r.recorded
            .iter()
            .filter(|(k, _, _)| k.ends_with("camera_arm_driver/joint_state"))
            .map(|(_, _, b)| b.clone())
            .collect()
    };
    let hold = |r: &RunReport| {
        r.safety[0]
            .transitions
            .iter()
            .find(|t| t.to == State::Hold)
            .map(|t| (t.time_ns, t.reason.clone()))
    };
    let dropped: u64 = attacked.dropped.values().map(|(n, _)| n).sum();
    println!(
        "forged wall forces: {} sent, {dropped} dropped with a reason; quiet hold {:?}, attacked hold {:?}",
        6 * attacked.cycles,
        hold(&quiet),
        hold(&attacked)
    );
    assert!(hold(&quiet).is_some(), "the real force passes 0.03 N");
    assert_eq!(hold(&attacked), hold(&quiet));
    assert!(states(&quiet).len() > 90);
    assert_eq!(states(&attacked), states(&quiet), "moved exactly alike");
    assert_eq!(attacked.received, quiet.received, "no forgery accepted");
}

/// A URDF robot's model carries the URDF's own inertials: its joint-space
/// mass matrix (MuJoCo's `mj_fullM`, armature aside) equals Pinocchio's
/// CRBA on the URDF itself, the hand's fingers locked at zero, at 20
/// configurations across the limits.
#[test]
fn a_urdf_robots_mass_matrix_on_mujoco_equals_pinocchios() {
    let dir = temp_dir("mujoco-inertia");
    let file = repo_root().join("workspaces/robots/franka-panda-urdf.toml");
    let out = dir.join("panda.xml");
    let st = Command::new(built_plugins_dir().join("trocar"))
        .args([
            "mjcf",
            "--no-wall",
            "--q",
            "0,-0.3,0,-2.0,0,1.8,0.8",
            "--robot",
        ])
        .arg(&file)
        .arg("-o")
        .arg(&out)
        .status()
        .expect("trocar runs");
    assert!(st.success());
    let chain = trocar_kinematics::load_robot(&file, None, None).unwrap();
    let configurations =
        trocar_integration_tests::random_configurations(&chain, 20, 0x28, f64::INFINITY);
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    let reply = run_python(
        "mujoco_mass_matrix.py",
        &json!({
            "model": out,
            "urdf": repo_root().join("workspaces/robots/panda/panda.urdf"),
            "joints": names,
            "configurations": configurations,
        }),
    );
    let worst = reply["worst"].as_f64().unwrap();
    let largest = reply["largest"].as_f64().unwrap();
    println!(
        "Panda URDF on MuJoCo vs Pinocchio: mass matrices differ by at most {worst:e} (largest entry {largest:.3} kg·m²); moving mass {:.3} kg",
        reply["total_mass"]
    );
    assert!(largest > 0.1, "{reply}");
    assert!(worst < 1e-10, "{reply}");
}

/// The three-arm room with every driver on MuJoCo (the camera a DH arm of
/// capsules, the instruments URDF xArms with their own inertials): the
/// camera stays engaged, a jaw opens through its supervisor, the walls
/// feel a fraction of a newton, and the scripted handover is still held
/// by the shaft check.
#[test]
fn the_three_arm_room_runs_on_mujoco_and_its_handover_is_still_held() {
    let _ = built_plugins_dir();
    let dir = temp_dir("mujoco-room");
    let robots = repo_root().join("workspaces/robots");
    let text = std::fs::read_to_string(repo_root().join("workspaces/or-three-arms.toml"))
        .unwrap()
        .replace("\"robots/", &format!("\"{}/", robots.display()));
    assert_eq!(text.matches("plugin = \"driver-sim\"").count(), 3);
    let ws = dir.join("room.toml");
    std::fs::write(
        &ws,
        text.replace("plugin = \"driver-sim\"", "plugin = \"driver-mujoco\""),
    )
    .unwrap();
    let r = run_workspace(&ws, &dir.join("run"), None);
    assert!(r.faults.is_empty(), "{:?}", r.faults);
    let state = |robot: &str| r.safety.iter().find(|s| s.robot == robot).unwrap();
    assert_eq!(state("camera_arm").state, State::Engaged);
    let mut line = Vec::new();
    for robot in ["tool_left", "tool_right"] {
        let s = state(robot);
        let hold = s.transitions.iter().find(|t| t.to == State::Hold);
        let hold = hold.unwrap_or_else(|| panic!("{robot}: {:#?}", s.transitions));
        assert!(
            hold.reason.contains("shaft would come within"),
            "{}",
            hold.reason
        );
        let force = metric(
            &r,
            &format!("supervisor/{robot}_state"),
            "trocar_force_max_n",
        );
        assert!(force > 0.0 && force < 1.0, "{robot}: {force} N");
        line.push(format!(
            "{robot} HOLD at {:.2} s, wall force max {force:.3} N",
            hold.time_ns as f64 * 1e-9
        ));
    }
    let opened = metric(&r, "supervisor/tool_left_state", "gripper_opening");
    assert!(opened > 0.5, "the left jaw opened: {opened}");
    println!(
        "the room on MuJoCo: {}; left jaw at {opened:.3}",
        line.join("; ")
    );
}

/// A timestep that does not divide the period, or so small that a cycle
/// would take more than 10 000 physics steps, is refused at `create`,
/// saying what to change.
#[test]
fn bad_timesteps_are_refused_saying_what_to_change() {
    let _ = built_plugins_dir();
    let dir = temp_dir("mujoco-timestep");
    for (i, (step, says)) in [
        ("0.003", "does not divide the control period"),
        ("0.0000001", "at most 10000"),
    ]
    .into_iter()
    .enumerate()
    {
        let ws = workspace(&dir, &format!("ws{i}.toml"), |t| {
            edit(&t, "timestep = 0.001 ", &format!("timestep = {step} "))
        });
        let ws = trocar_runtime::Workspace::load(&ws).unwrap_or_else(|p| panic!("{p}"));
        let checked = trocar_runtime::check(ws).unwrap_or_else(|p| panic!("{p}"));
        let Err(err) = trocar_runtime::prepare(checked, &dir.join(format!("run{i}"))) else {
            panic!("timestep {step} was accepted");
        };
        let err = err.to_string();
        assert!(err.contains(says) && err.contains("timestep"), "{err}");
    }
}
