//! Faults and stops in the graph: a C plugin writing to a wrong port, a
//! faulting `safety = true` sink, an e-stop during a jaw's motion, and
//! `check --create` finding bad configuration at its lines.

use super::*;

fn c_plugin_dir(tag: &str) -> PathBuf {
    let dir = temp_dir(tag);
    build_c_plugin(
        &repo_root().join("tests/plugins/c/wrong_port.c"),
        "wrong-port",
        &dir,
    );
    build_c_plugin_with(
        &repo_root().join("tests/plugins/c/watchdog.c"),
        "watchdog",
        &dir,
        &["-DFAULT_AT=31".to_string()],
    );
    dir
}

#[test]
fn a_c_plugin_writing_to_a_wrong_port_fails_the_run_loudly() {
    let dir = c_plugin_dir("graph-wrong-port");
    let text = shipped("lwa3-camera.toml")
        .replace(
            "name = \"lwa3-camera\"",
            &format!(
                "name = \"wrong-port\"\nplugin_dirs = [\"{}\"]",
                dir.display()
            ),
        )
        .replace("plugin = \"input-script\"", "plugin = \"wrong-port\"")
        .replace("keys = [{ t = 0.0, u = [0.0872, 0.61, 0.0, 0.05] }]", "");
    let ws = write_workspace(&dir, "ws.toml", &text);
    let runs = dir.join("runs");
    let out = trocar(&[
        "run",
        ws.to_str().unwrap(),
        "--duration",
        "5",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    let run_dir = std::fs::read_dir(&runs)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let events = std::fs::read_to_string(run_dir.join("events.csv")).unwrap();
    let rows = events
        .lines()
        .filter(|l| l.contains(",surgeon,fault,") && l.contains("port 3"))
        .count();
    let error_lines = err
        .lines()
        .filter(|l| l.contains("ERROR") && l.contains("port 3"))
        .count();
    println!(
        "wrong_port exit={:?} error_lines={error_lines} event_rows={rows}",
        out.status.code()
    );
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(error_lines, 1, "the first refusal of the port, once: {err}");
    assert_eq!(rows, 1, "{events}");
    assert!(
        err.contains("surgeon: 5 write(s) refused by the host (first on port 3)"),
        "{err}"
    );
}

/// A `safety = true` watchdog sink faults at its 31st step: its robot is in
/// HOLD in that cycle and does not move after.
#[test]
fn a_faulting_safety_sink_holds_its_robot_within_one_cycle() {
    let dir = c_plugin_dir("graph-watchdog");
    let text = shipped("lwa3-camera.toml")
        .replace("rate_hz = 1.0\nduration_s = 100.0", "rate_hz = 100.0\nduration_s = 1.0")
        .replace("gain = 0.3", "gain = 30.0")
        .replace("name = \"lwa3-camera\"", &format!("name = \"watchdog\"\nplugin_dirs = [\"{}\"]", dir.display()))
        .replace("keys = [{ t = 0.0, u = [0.0872, 0.61, 0.0, 0.05] }]", "keys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }, { t = 1.0, u = [0.0, 0.3, 0.0, 0.03], ramp = true }]")
        .replacen(
            "[[bindings]]\nfrom = \"surgeon/camera_command\"",
            "[[instances]]\nname = \"watchdog\"\nplugin = \"watchdog\"\nrobot = \"camera_arm\"\nsafety = true\n\n[[bindings]]\nfrom = \"camera_arm_driver/joint_state\"\nto = \"watchdog/joint_state\"\n\n[[bindings]]\nfrom = \"surgeon/camera_command\"",
            1,
        );
    let r = run_text(&dir, "ws.toml", &text, None);
    let fault = r
        .faults
        .iter()
        .find(|f| f.instance == "watchdog")
        .expect("the watchdog faulted");
    let hold = r.safety[0]
        .transitions
        .iter()
        .find(|t| t.to == State::Hold)
        .expect("a hold");
    let fault_ns = (fault.time_s * 1e9).round() as u64;
    let states: Vec<(u64, Vec<f64>)> = r
        .recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("/camera_arm_driver/joint_state"))
        .map(|(_, t, b)| (*t, JointState::decode(b).unwrap().position))
        .collect();
    let at_hold = states
        .iter()
        .find(|(t, _)| *t >= hold.time_ns)
        .unwrap()
        .1
        .clone();
    let motion = states
        .iter()
        .filter(|(t, _)| *t > hold.time_ns + 10_000_000)
        .flat_map(|(_, q)| q.iter().zip(&at_hold).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    let moving_before = states
        .iter()
        .find(|(t, _)| *t == fault_ns - 10_000_000)
        .unwrap()
        .1
        != states[0].1;
    println!(
        "safety_sink fault_at={:.3} s hold_at={:.3} s cycles={} motion_after_hold_rad={motion:e} reason=\"{}\"",
        fault.time_s,
        hold.time_ns as f64 * 1e-9,
        (hold.time_ns - fault_ns) / 10_000_000,
        fault.reason
    );
    assert!(moving_before, "the arm was moving before the fault");
    assert_eq!(
        fault.reason,
        "watchdog: the joint state looks wrong (test fault)"
    );
    assert!(
        hold.time_ns <= fault_ns + 10_000_000,
        "HOLD within one cycle"
    );
    assert!(
        motion < 1e-3,
        "the arm stands after the hold (it may finish one step): {motion}"
    );
    assert_eq!(
        r.safety[0].state,
        State::Hold,
        "and stays held: nothing watches it any more"
    );
}

/// The three-arm OR with an e-stop at 5 s while the left jaw is opening:
/// the jaw stops where it is.
#[test]
fn an_estop_stops_a_moving_jaw() {
    let dir = temp_dir("graph-jaw");
    let text = shipped("or-three-arms.toml").replace(
        "# --- recording ---",
        "[[instances]]\nname = \"console\"\nplugin = \"input-script\"\n[instances.config]\nkeys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }]\norders = [{ t = 5.0, action = \"estop\" }]\n\n# --- recording ---",
    );
    let r = run_text(&dir, "or.toml", &text, Some(7.0));
    let jaw: Vec<(u64, f64)> = r
        .recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("/left_driver/gripper_state"))
        .map(|(_, t, b)| (*t, GripperState::decode(b).unwrap().opening))
        .collect();
    let estop = 5_000_000_000u64;
    let before = jaw
        .iter()
        .rev()
        .find(|(t, _)| *t < estop - 10_000_000)
        .unwrap();
    let earlier = jaw
        .iter()
        .rev()
        .find(|(t, _)| *t < estop - 500_000_000)
        .unwrap();
    let fault = r.safety.iter().find(|s| s.robot == "tool_left").unwrap();
    let fault_at = fault
        .transitions
        .iter()
        .find(|t| t.to == State::Fault)
        .unwrap()
        .time_ns;
    let stood = jaw
        .iter()
        .find(|(t, _)| *t >= fault_at + 10_000_000)
        .unwrap()
        .1;
    let after = jaw
        .iter()
        .filter(|(t, _)| *t >= fault_at + 10_000_000)
        .map(|(_, o)| (o - stood).abs())
        .fold(0.0, f64::max);
    println!(
        "estop_jaw opening_at_4.5s={:.4} opening_before_estop={:.4} fault_at={:.3} s opening_after={stood:.4} jaw_motion_after_estop={after:e}",
        earlier.1,
        before.1,
        fault_at as f64 * 1e-9
    );
    assert!(before.1 > earlier.1 + 1e-3, "the jaw was opening");
    assert!(
        fault_at <= estop + 20_000_000,
        "FAULT within two cycles of the order"
    );
    assert_eq!(after, 0.0, "no jaw motion after the e-stop");
    assert!(stood < 1.0 - 1e-3, "the jaw did not finish opening");
}

#[test]
fn check_create_finds_a_nan_gain_and_a_misspelt_key_at_their_lines() {
    let dir = temp_dir("graph-create");
    for (tag, from, to, what) in [
        ("nan", "gain = 0.3", "gain = nan", "gain"),
        (
            "typo",
            "interpolation_points = 5",
            "interpolation_pionts = 5",
            "interpolation_pionts",
        ),
    ] {
        let text = shipped("lwa3-camera.toml").replace(from, to);
        let line = text.lines().position(|l| l == to).unwrap() + 1;
        let ws = write_workspace(&dir, &format!("{tag}.toml"), &text);
        let plain = trocar(&["check", ws.to_str().unwrap()]);
        let out = trocar(&["check", "--create", ws.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        println!(
            "check_create {tag}: plain_check_exit={:?} create_exit={:?} line={line}",
            plain.status.code(),
            out.status.code()
        );
        if tag == "typo" {
            // The plugin declares its keys (ABI 1.2): plain check catches
            // the typo already, at its line, with the declared name.
            let plain_err = String::from_utf8_lossy(&plain.stderr);
            assert_eq!(plain.status.code(), Some(1), "{plain_err}");
            assert!(
                plain_err.contains(&format!("{tag}.toml:{line}:"))
                    && plain_err.contains("did you mean `interpolation_points`?"),
                "{plain_err}"
            );
        } else {
            // A NaN is a float: only the plugin's create refuses it.
            assert!(
                plain.status.success(),
                "without --create the plugin is not asked"
            );
        }
        assert_eq!(out.status.code(), Some(1));
        assert!(
            err.contains(&format!("{tag}.toml:{line}:")) && err.contains(what),
            "{err}"
        );
    }
    let ok = trocar(&[
        "check",
        "--create",
        repo_root()
            .join("workspaces/lwa3-camera.toml")
            .to_str()
            .unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(
        String::from_utf8_lossy(&ok.stdout).contains("every instance created and destroyed (6)")
    );
}
