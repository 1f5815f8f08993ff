//! The OpenIGTLink plugins in a running workspace, and a registered
//! trocar point used by the run.

use std::io::Write;
use std::process::Command;
use std::time::{Duration, Instant};

use trocar_igtl::{Content, Message};
use trocar_integration_tests::repo_root;

use super::register::{numbers, pivoting_csv, trocar_cli};
use super::{free_port, peer, workspace_with};

fn run_dir(runs: &std::path::Path) -> std::path::PathBuf {
    std::fs::read_dir(runs)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path()
}

/// The main workspace with an `input-igtl` instance `stylus` reading
/// `device` from a server on `port`, its pose and status logged.
fn stylus_workspace(
    dir: &std::path::Path,
    name: &str,
    port: u16,
    device: &str,
) -> std::path::PathBuf {
    workspace_with(
        dir,
        name,
        &format!(
            r#"
[[instances]]
name = "stylus"
plugin = "input-igtl"
[instances.config]
connect = "127.0.0.1:{port}"
device = "{device}"

[[bindings]]
from = "stylus/pose"
to = "logger/in7"

[[bindings]]
from = "stylus/status"
to = "logger/in8"
"#
        ),
    )
}

/// `trocar run --realtime --duration 4` of `ws` into `runs`.
fn run_4_s(ws: &std::path::Path, runs: &std::path::Path) -> std::process::Output {
    Command::new(trocar_cli())
        .args([
            "run",
            "--quiet",
            "--realtime",
            "--duration",
            "4",
            "--runs-dir",
        ])
        .arg(runs)
        .arg(ws)
        .output()
        .unwrap()
}

/// The translation (m) of every pose the logger wrote for `stylus`.
fn logged_translations(rd: &std::path::Path) -> Vec<[f64; 3]> {
    let pose = std::fs::read_to_string(rd.join("stylus.pose.csv")).unwrap();
    pose.lines()
        .skip(1)
        .map(|l| {
            let r: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            // vec8 → translation: t = 2 D P*.
            let p = trocar_dq::Quaternion::new(r[1], r[2], r[3], r[4]);
            let d = trocar_dq::Quaternion::new(r[5], r[6], r[7], r[8]);
            let t = ((d * p.conjugate()) * 2.0).to_array();
            [t[1], t[2], t[3]]
        })
        .collect()
}

/// The last `stylus` status row, by value name.
fn last_status(rd: &std::path::Path) -> std::collections::BTreeMap<String, f64> {
    let status = std::fs::read_to_string(rd.join("stylus.status.csv")).unwrap();
    let h: Vec<&str> = status.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = status.lines().last().unwrap().split(',').collect();
    h.iter()
        .zip(row)
        .skip(1)
        .map(|(k, v)| (k.trim_matches('"').to_string(), v.parse().unwrap()))
        .collect()
}

#[test]
fn input_igtl_publishes_a_trackers_pose_in_a_running_workspace() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-input");
    let port = free_port();
    let mut child = peer(&["server", &port.to_string()]);
    let ws = stylus_workspace(&dir, "input", port, "StylusToTracker");
    let runs = dir.join("runs");
    let o = run_4_s(&ws, &runs);
    let _ = child.kill();
    let _ = child.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rd = run_dir(&runs);
    let t = *logged_translations(&rd).last().expect("a pose row");
    println!("input_igtl translation_m={t:?}");
    for (a, b) in t.iter().zip([0.0125, -0.04025, 0.3]) {
        assert!((a - b).abs() < 1e-6, "{t:?}");
    }
    let at = last_status(&rd);
    println!(
        "input_igtl received={} refused={} stale={}",
        at["received"], at["refused"], at["stale"]
    );
    assert!(at["received"] >= 1.0);
    assert_eq!(at["refused"], 0.0);
    assert_eq!(at["connected"], 1.0);
    // The tracker's own time of the pose (the peer stamps 1700000000.25),
    // and how long after it the pose arrived by this machine's clock.
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    println!(
        "input_igtl tracker_time_s={} tracker_delay_s={}",
        at["tracker_time_s"], at["tracker_delay_s"]
    );
    assert!((at["tracker_time_s"] - 1_700_000_000.25).abs() < 1e-6);
    let delay = now - 1_700_000_000.25;
    assert!((at["tracker_delay_s"] - delay).abs() < 30.0, "{delay}");
}

#[test]
fn sink_igtl_sends_the_endoscope_pose_to_a_navigation_server() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-sink");
    let port = free_port();
    let child = peer(&["listen", &port.to_string(), "8"]);
    let ws = workspace_with(
        &dir,
        "sink",
        &format!(
            r#"
[[instances]]
name = "navigation"
plugin = "sink-igtl"
robot = "camera_arm"
[instances.config]
connect = "127.0.0.1:{port}"
device = "EndoscopeToWorld"

[[bindings]]
from = "camera_arm_driver/joint_state"
to = "navigation/joint_state"
"#
        ),
    );
    let runs = dir.join("runs");
    let o = run_4_s(&ws, &runs);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let got: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        !got.is_empty(),
        "pyigtl received nothing: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        got.iter()
            .all(|m| m["device"] == "EndoscopeToWorld" && m["type"] == "TRANSFORM")
    );
    // Each pose received is the kinematics' FKM of the joint state logged
    // at its timestamp (pyigtl keeps the latest per device, so which
    // cycles it saw depends on timing; each one it saw must be right).
    let chain = trocar_kinematics::load_robot(
        &repo_root().join("workspaces/robots/schunk-lwa3-endoscope.toml"),
        None,
        None,
    )
    .unwrap();
    let states =
        std::fs::read_to_string(run_dir(&runs).join("camera_arm_driver.joint_state.csv")).unwrap();
    let rows: Vec<Vec<f64>> = states
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let mut worst = 0.0f64;
    for m in &got {
        let ts = m["timestamp"].as_f64().unwrap();
        let row = rows
            .iter()
            .find(|r| (r[0] - ts).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no joint state at t = {ts}"));
        let want = chain.fkm(&row[1..8]).unwrap().translation();
        for i in 0..3 {
            let have = m["matrix"][i][3].as_f64().unwrap();
            worst = worst.max((have - want[i] * 1000.0).abs());
        }
    }
    println!(
        "sink_igtl messages={} max_diff_from_fkm_mm={worst:e}",
        got.len()
    );
    assert!(worst < 1e-3, "{worst} mm");
}

#[test]
fn input_igtl_refuses_a_hostile_tracker_and_keeps_the_valid_poses() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-input-attack");
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    // Each connection: a corrupted TRANSFORM, a TRANSFORM of another
    // device, then valid ones; after 1 s a header announcing 100 MB (the
    // plugin drops the connection and reconnects).
    let server = std::thread::spawn(move || {
        listener.set_nonblocking(false).unwrap();
        let deadline = Instant::now() + Duration::from_secs(6);
        let mut connections = 0;
        while Instant::now() < deadline {
            let Ok((mut s, _)) = listener.accept() else {
                break;
            };
            connections += 1;
            let pose = |dev: &str, x: f32| {
                Message::new(
                    dev,
                    0.0,
                    Content::Transform([
                        [1.0, 0.0, 0.0, x],
                        [0.0, 1.0, 0.0, 0.0],
                        [0.0, 0.0, 1.0, 0.0],
                    ]),
                )
                .encode()
                .unwrap()
            };
            let mut bad = pose("Tool", 999.0);
            let n = bad.len();
            bad[n - 1] ^= 1;
            let _ = s.write_all(&bad);
            let _ = s.write_all(&pose("Other", 555.0));
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(1) {
                if s.write_all(&pose("Tool", 100.0)).is_err() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let mut huge = pose("Tool", 1.0);
            huge[42..50].copy_from_slice(&100_000_000u64.to_be_bytes());
            let _ = s.write_all(&huge[..58]);
            std::thread::sleep(Duration::from_millis(200));
            if connections >= 3 {
                break;
            }
        }
        connections
    });
    let ws = stylus_workspace(&dir, "attack", port, "Tool");
    let runs = dir.join("runs");
    let o = run_4_s(&ws, &runs);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let connections = server.join().unwrap();
    let rd = run_dir(&runs);
    // Every pose published is the valid one (x = 100 mm): neither the
    // corrupted 999 nor the other device's 555.
    let poses = logged_translations(&rd);
    assert!(!poses.is_empty());
    for t in &poses {
        assert!((t[0] - 0.1).abs() < 1e-9, "{t:?}");
    }
    let at = last_status(&rd);
    println!(
        "input_igtl_attack connections={connections} poses={} received={} refused={}",
        poses.len(),
        at["received"],
        at["refused"]
    );
    assert!(
        at["refused"] >= 2.0,
        "the bad CRC and the 100 MB header of the first connection"
    );
    assert!(connections >= 2, "it reconnected after the dropped stream");
}

/// The tracker's `rcm_error_max` from `trocar run`'s summary, metres (it
/// prints millimetres).
fn rcm_max(out: &str) -> f64 {
    out.lines()
        .find_map(|l| {
            let mut it = l.split_whitespace();
            (it.next() == Some("rcm_error_max"))
                .then(|| it.next().and_then(|v| v.parse::<f64>().ok()))
                .flatten()
        })
        .map(|mm| mm / 1000.0)
        .unwrap_or_else(|| panic!("no rcm_error_max in:\n{out}"))
}

/// `trocar register trocar --write ws --robot camera_arm` on synthetic
/// pivoting about `truth` (m), tracker = robot base (an identity
/// registration); its `--json`.
fn register_and_write(
    dir: &std::path::Path,
    truth: [f64; 3],
    ws: &std::path::Path,
) -> serde_json::Value {
    let csv = dir.join("pivoting.csv");
    pivoting_csv(truth.map(|v| v * 1e3), &csv);
    let tf = dir.join("identity.json");
    std::fs::write(
        &tf,
        r#"{"transform": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1], "rms_mm": 0}"#,
    )
    .unwrap();
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--json", "--poses"])
        .arg(&csv)
        .arg("--to-robot")
        .arg(&tf)
        .arg("--write")
        .arg(ws)
        .args(["--robot", "camera_arm"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn a_registered_trocar_written_to_the_workspace_runs_the_task_with_the_same_rcm_error() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-write");
    let ws = workspace_with(&dir, "registered", "");
    let original = dir.join("original.toml");
    std::fs::copy(&ws, &original).unwrap();
    // The endoscope at the initial joints: where the trocar is.
    let k = Command::new(trocar_cli())
        .args([
            "kinematics",
            "--json",
            "--q",
            "0,0.75,0,0.75,0,1.5,0",
            "--robot",
        ])
        .arg(repo_root().join("workspaces/robots/schunk-lwa3-endoscope.toml"))
        .output()
        .unwrap();
    let kin: serde_json::Value = serde_json::from_slice(&k.stdout).unwrap();
    let t0 = numbers(&kin["translation"]);
    let v = register_and_write(&dir, [t0[0], t0[1], t0[2]], &ws);
    let p = numbers(&v["point_m"]);
    let offset = p
        .iter()
        .zip(&t0)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    let written = std::fs::read_to_string(&ws).unwrap();
    assert!(written.contains("trocar = { point = ["), "{written}");
    assert!(
        written.contains("# the surgeon's view") || written.contains('#'),
        "comments kept"
    );
    // §3.3 with each RCM: the same RCM error, to within the registration's offset.
    let run = |w: &std::path::Path, tag: &str| {
        let o = Command::new(trocar_cli())
            .args(["run", "--duration", "30", "--runs-dir"])
            .arg(dir.join(format!("runs-{tag}")))
            .arg(w)
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(o.status.success(), "{text}");
        rcm_max(&text)
    };
    let (a, b) = (run(&original, "start-pose"), run(&ws, "registered"));
    println!(
        "registered_trocar offset_mm={:.4} rcm_error_max_start_pose_m={a:e} rcm_error_max_registered_m={b:e}",
        offset * 1e3
    );
    assert!(
        (a - b).abs() <= offset + 1e-6,
        "{a} vs {b} (offset {offset})"
    );
    // A trocar 5 mm away from where the arm starts is refused before anything moves.
    let far = written.replace(
        &format!("point = [{}", p[0]),
        &format!("point = [{}", p[0] + 0.005),
    );
    let far_ws = dir.join("far.toml");
    std::fs::write(&far_ws, far).unwrap();
    let o = Command::new(trocar_cli())
        .args(["run", "--duration", "3"])
        .arg("--runs-dir")
        .arg(dir.join("runs-far"))
        .arg(&far_ws)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && text.contains("from the effector at the initial joints"),
        "{text}"
    );
}

/// The LWA3 endoscope's effector at the main workspace's initial joints,
/// m (its own base frame): where the trocar is.
fn endoscope_start() -> [f64; 3] {
    trocar_kinematics::load_robot(
        &repo_root().join("workspaces/robots/schunk-lwa3-endoscope.toml"),
        None,
        None,
    )
    .unwrap()
    .fkm(&[0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0])
    .unwrap()
    .translation()
}

/// The main workspace checked with `robot_extra` lines in the camera arm's
/// table (after its `initial_joints`).
fn checked_with(
    dir: &std::path::Path,
    name: &str,
    robot_extra: &str,
) -> Result<trocar_runtime::Checked, String> {
    let p = workspace_with(dir, name, "");
    let joints = "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n";
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains(joints));
    std::fs::write(
        &p,
        text.replacen(joints, &format!("{joints}{robot_extra}\n"), 1),
    )
    .unwrap();
    let ws = trocar_runtime::Workspace::load(&p).map_err(|e| e.to_string())?;
    trocar_runtime::check(ws).map_err(|e| e.to_string())
}

#[test]
fn the_supervisor_guards_the_registered_trocar_the_controllers_use() {
    use trocar_runtime::safety::RcmSetting;
    let _ = trocar_integration_tests::plugins::built_plugins_dir();
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-supervisor");
    let t0 = endoscope_start();
    let at = |dy: f64| {
        format!(
            "trocar = {{ point = [{}, {}, {}] }}",
            t0[0],
            t0[1] + dy,
            t0[2]
        )
    };
    // Without a trocar the supervisor takes the start pose.
    let c = checked_with(&dir, "none", "").unwrap();
    assert_eq!(c.safety["camera_arm"].rcm, RcmSetting::Start);
    // With one, the registered point, 1.5 mm from the start pose.
    let c = checked_with(&dir, "registered", &at(0.0015)).unwrap();
    assert_eq!(
        c.safety["camera_arm"].rcm,
        RcmSetting::Registered([t0[0], t0[1] + 0.0015, t0[2]])
    );
    assert!(
        c.safety["camera_arm"]
            .to_string()
            .contains("rcm at the registered trocar"),
        "{}",
        c.safety["camera_arm"]
    );
    // An explicit safety.rcm is kept.
    let c = checked_with(
        &dir,
        "explicit",
        &format!("{}\n[robots.safety]\nrcm = \"off\"", at(0.0015)),
    )
    .unwrap();
    assert_eq!(c.safety["camera_arm"].rcm, RcmSetting::Off);
    // 5 mm away: refused at check, before anything is created.
    let e = checked_with(&dir, "far", &at(0.005)).unwrap_err();
    assert!(e.contains("5.00 mm") && e.contains("max_offset_mm"), "{e}");
    // Within max_offset_mm but beyond the supervisor's bound: refused too.
    let e = checked_with(
        &dir,
        "bound",
        &format!(
            "trocar = {{ point = [{}, {}, {}], max_offset_mm = 5.0 }}\n[robots.safety]\nrcm_bound_mm = 1.0",
            t0[0],
            t0[1] + 0.0015,
            t0[2]
        ),
    );
    // (An explicit bound and no explicit rcm: the registered point is used.)
    let e = e.unwrap_err();
    assert!(e.contains("rcm_bound_mm (1.00 mm)"), "{e}");
    // Malformed: two numbers.
    let e = checked_with(&dir, "short", "trocar = { point = [0.1, 0.2] }").unwrap_err();
    assert!(e.contains("three numbers"), "{e}");
}

/// `--write` to a robot placed by a `base`: the point, registered in the
/// robot's base frame, is written in the room's, and the workspace checks
/// (the arm starts at it).
#[test]
fn register_write_applies_the_robots_base() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-write-base");
    let ws = workspace_with(&dir, "placed", "");
    let joints = "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n";
    let text = std::fs::read_to_string(&ws).unwrap();
    let base =
        "base = { translation = [0.5, -0.2, 0.1], axis = [0.0, 0.0, 1.0], angle = \"pi/2\" }\n";
    std::fs::write(&ws, text.replacen(joints, &format!("{joints}{base}"), 1)).unwrap();
    let t0 = endoscope_start();
    let v = register_and_write(&dir, t0, &ws);
    let (p, w) = (numbers(&v["point_m"]), numbers(&v["written_m"]));
    // A quarter turn about z, then the translation.
    let want = [0.5 - p[1], -0.2 + p[0], 0.1 + p[2]];
    let off = (0..3).map(|i| (w[i] - want[i]).abs()).fold(0.0, f64::max);
    println!("register_write_base point_m={p:?} written_m={w:?} max_diff_m={off:e}");
    assert!(off < 1e-12, "{w:?} vs {want:?}");
    let written = std::fs::read_to_string(&ws).unwrap();
    assert!(written.contains(&format!("point = [{}", w[0])), "{written}");
    let c = Command::new(trocar_cli())
        .arg("check")
        .arg(&ws)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&c.stdout);
    assert!(
        c.status.success() && out.contains("rcm at the registered trocar"),
        "{out}{}",
        String::from_utf8_lossy(&c.stderr)
    );
}
