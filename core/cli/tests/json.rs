//! `--json` on the commands scripts read: each prints one JSON document
//! on stdout (nothing else), with the fields docs/cli.md lists.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

mod common;
use common::trocar;

/// Runs `trocar args`; its exit status and its stdout parsed as JSON.
fn json(args: &[&str]) -> (bool, serde_json::Value) {
    let out = trocar(args);
    let v = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{args:?}: stdout is not one JSON document ({e}):\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.success(), v)
}

#[test]
fn check_lists_the_workspace_or_every_problem_with_its_place() {
    let (ok, v) = json(&["check", "workspaces/lwa3-camera.toml", "--json"]);
    assert!(ok, "{v}");
    assert_eq!(v["valid"], true);
    assert_eq!(v["workspace"], "lwa3-camera");
    assert_eq!(v["clock"], "simulated");
    assert_eq!(v["robots"]["camera_arm"], 7);
    let instances = v["instances"].as_array().unwrap();
    assert!(
        instances
            .iter()
            .any(|i| i["plugin"] == "controller-camera-rcm"),
        "{v}"
    );
    let schedule = v["graph"]["schedule"].as_array().unwrap();
    assert_eq!(
        schedule.len(),
        v["graph"]["nodes"].as_u64().unwrap() as usize
    );
    // A bad workspace: exit 1, and the problem where the text check puts it.
    let (ok, v) = json(&[
        "check",
        "tests/fixtures/workspaces/type-mismatch.toml",
        "--json",
    ]);
    assert!(!ok);
    assert_eq!(v["valid"], false);
    let p = &v["problems"][0];
    assert!(
        p["file"].as_str().unwrap().ends_with("type-mismatch.toml"),
        "{p}"
    );
    assert_eq!(p["line"], 26);
    assert!(p["column"].as_u64().unwrap() >= 1);
    assert!(
        p["message"]
            .as_str()
            .unwrap()
            .contains("carries CameraCommand"),
        "{p}"
    );
    let (ok, v) = json(&[
        "check",
        "tests/fixtures/workspaces/syntax-error.toml",
        "--json",
    ]);
    assert!(!ok && v["problems"][0]["line"] == 3, "{v}");
}

#[test]
fn plugins_lists_each_with_its_ports_and_keys() {
    let (ok, v) = json(&["plugins", "--json"]);
    assert!(ok);
    let plugins = v["plugins"].as_array().unwrap();
    let logger = plugins
        .iter()
        .find(|p| p["name"] == "sink-logger")
        .expect("sink-logger is found");
    assert_eq!(logger["kind"], "sink");
    assert_eq!(logger["abi"][0], 1);
    assert!(
        logger["ports"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["direction"] == "output")
    );
    let (ok, one) = json(&["plugins", "--config", "controller-camera-rcm", "--json"]);
    assert!(ok);
    let keys = one["plugins"][0]["config"]
        .as_array()
        .expect("declared keys");
    let gain = keys.iter().find(|k| k["name"] == "gain").expect("gain");
    assert_eq!(gain["type"], "float");
}

#[test]
fn fmu_info_describes_every_variable() {
    let dir = std::env::temp_dir().join(format!("trocar-json-fmu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fmu = dir.join("camera.fmu");
    let out = trocar(&[
        "fmu",
        "export",
        "--controller",
        "camera-rcm",
        "--robot",
        "workspaces/robots/schunk-lwa3-endoscope.toml",
        "-o",
        fmu.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (ok, v) = json(&["fmu", "info", fmu.to_str().unwrap(), "--json"]);
    assert!(ok);
    assert_eq!(v["fmi_version"], "2.0");
    assert_eq!(v["loads"], true);
    assert_eq!(v["co_simulation"]["model_identifier"], "trocar_camera_rcm");
    assert_eq!(v["default_experiment"]["step_size"], 1.0);
    let vars = v["variables"].as_array().unwrap();
    // 4 commands, 7 joints in and out, 3 outputs, 6 parameters.
    assert_eq!(vars.len(), 4 + 14 + 3 + 6);
    let q1 = vars.iter().find(|x| x["name"] == "q_1").unwrap();
    assert_eq!(q1["causality"], "input");
    assert_eq!(q1["type"], "Real");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_and_report_summarise_for_scripts() {
    let runs = std::env::temp_dir().join(format!("trocar-json-run-{}", std::process::id()));
    let (ok, v) = json(&[
        "run",
        "workspaces/lwa3-camera.toml",
        "-q",
        "--json",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]);
    assert!(ok, "{v}");
    assert_eq!(v["cycles"], 100);
    assert_eq!(v["clock"], "simulated");
    assert!(v["cycles_over_period"].is_null());
    let tracker = &v["metrics"]["trocar/lwa3-camera/tracker/metrics"];
    let rcm = tracker["rcm_error_max_m"].as_f64().unwrap();
    assert!(rcm > 0.0 && rcm < 1e-3, "{tracker}");
    assert_eq!(v["safety"][0]["robot"], "camera_arm");
    assert_eq!(v["safety"][0]["state"], "ENGAGED");
    assert_eq!(v["failures"].as_array().unwrap().len(), 0);
    let logs = std::path::PathBuf::from(v["logs"].as_str().unwrap());
    let mcap = logs.join("run.mcap");
    // The summary's file figures are the closed file's, as `trocar info`
    // reads them.
    let (ok, info) = json(&["info", mcap.to_str().unwrap(), "--json"]);
    assert!(ok);
    assert_eq!(v["mcap"][0]["messages"], info["messages"], "{v}");
    assert_eq!(v["mcap"][0]["bytes"], info["bytes"]);
    assert_eq!(v["mcap"][0]["summary"], true);
    let plots = runs.join("plots");
    let (ok, r) = json(&[
        "report",
        mcap.to_str().unwrap(),
        "-o",
        plots.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{r}");
    assert_eq!(r["workspace"], "lwa3-camera");
    let wrote = r["wrote"].as_array().unwrap();
    assert!(
        wrote
            .iter()
            .any(|f| f.as_str().unwrap().ends_with("room.png")),
        "{r}"
    );
    for f in wrote {
        assert!(std::path::Path::new(f.as_str().unwrap()).is_file(), "{f}");
    }
    // The replay of the same run: every compared output identical.
    let (ok, p) = json(&["replay", mcap.to_str().unwrap(), "--json", "--strict"]);
    assert!(ok, "{p}");
    assert!(p["compared"].as_u64().unwrap() > 100, "{p}");
    assert_eq!(p["mismatches"], 0);
    let topics = p["topics"].as_array().unwrap();
    assert!(
        topics
            .iter()
            .any(|t| t["topic"] == "trocar/lwa3-camera/camera_arm_driver/joint_state")
    );
    let sum: u64 = topics.iter().map(|t| t["messages"].as_u64().unwrap()).sum();
    assert_eq!(sum, p["compared"].as_u64().unwrap());
    let _ = std::fs::remove_dir_all(&runs);
}
