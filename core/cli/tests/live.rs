//! `trocar run --foxglove`: a Python client of the Foxglove WebSocket
//! protocol (PyPI `websockets`) receives the run live — `/tf`, the scene,
//! the endoscope image — and what a hostile client sends changes nothing.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

mod common;
use common::{python, repo};

fn epoch_now_ns() -> u64 {
    u64::try_from(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos(),
    )
    .unwrap()
}

#[test]
fn a_websocket_client_sees_the_run_live_and_cannot_command_it() {
    let root = repo();
    let dir = std::env::temp_dir().join(format!("trocar-live-{}", std::process::id()));
    // The 100 Hz wall-clock workspace with the endoscope (light: 10 Hz),
    // served by its `[foxglove]` table (port 0: a free one).
    let ws = common::workspace_copy(
        &dir,
        "lwa3-camera-live.toml",
        "live",
        &|t| t,
        &(common::endoscope_on("logger/in14", "rate_hz = 10.0\nwidth = 320\nheight = 240")
            + "\n[foxglove]\nlisten = \"127.0.0.1:0\"\n"),
    );
    let before = epoch_now_ns();
    let mut child = Command::new(env!("CARGO_BIN_EXE_trocar"))
        .args(["run", ws.to_str().unwrap(), "--duration", "6"])
        .arg("--runs-dir")
        .arg(dir.join("runs"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The logger says where it serves (port 0: a free one).
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut url = None;
    let mut line = String::new();
    while err.read_line(&mut line).unwrap() > 0 {
        if let Some(at) = line.find("ws://") {
            url = Some(line[at..].split_whitespace().next().unwrap().to_string());
            break;
        }
        line.clear();
    }
    let url = url.expect("the live view's address on stderr");
    let out = Command::new(python())
        .arg(root.join("tests/python/foxglove_live.py"))
        .arg(&url)
        .arg("3")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the client failed: {}\n(install: python3 -m pip install -r tests/requirements.txt)",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let run = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}");
    println!("live: {}", v["received"]);
    // The SDK's name of foxglove.websocket.v1 (the same protocol).
    assert_eq!(v["subprotocol"], "foxglove.sdk.v1");
    let image = "trocar/lwa3-camera-live/endoscope/image";
    for (topic, schema) in [
        ("/tf", "foxglove.FrameTransforms"),
        ("/scene", "foxglove.SceneUpdate"),
        (image, "foxglove.CompressedImage"),
        ("/camera_arm/joint_states", "foxglove.JointStates"),
    ] {
        assert_eq!(v["advertised"][topic]["schemaName"], schema, "{topic}");
        assert!(
            v["received"][topic].as_u64().unwrap_or(0) >= 1,
            "{topic}: {}",
            v["received"]
        );
    }
    // 3 s of a 100 Hz loop: far more than one frame of the arm.
    assert!(
        v["received"]["/tf"].as_u64().unwrap() > 100,
        "{}",
        v["received"]
    );
    assert!(v["first"]["/tf"]["transforms"].as_array().unwrap().len() >= 10);
    assert_eq!(v["first"][image]["format"], "jpeg");
    assert_eq!(v["first"][image]["frame_id"], "camera_arm/camera");
    // The hostile client's e-stop and command went nowhere: the server
    // takes no client messages, and the arm ran to the end engaged with
    // its two start-up transitions only.
    let status = v["status"].to_string();
    assert!(
        status.contains("does not support clientPublish"),
        "{status}"
    );
    assert!(stdout.contains("ENGAGED at the end"), "{stdout}");
    assert!(stdout.contains("2 transitions"), "{stdout}");
    let after = epoch_now_ns();

    // The log of this wall-clock run is stamped in epoch time: its start
    // in the metadata, every record within the run's wall-clock span, and
    // every Foxglove stamp equal to its record's log time.
    let mcap = common::only_run_dir(&dir.join("runs")).join("run.mcap");
    let e = common::mcap_check(&mcap, "epoch");
    assert_eq!(e["clock"]["clock"], "wall", "{e}");
    let start: u64 = e["clock"]["start_epoch_ns"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((before..after).contains(&start), "{before} {start} {after}");
    assert!(e["clock"]["start_time"].as_str().unwrap().ends_with('Z'));
    let (first, last) = (e["first"].as_u64().unwrap(), e["last"].as_u64().unwrap());
    assert!(first >= start && last <= after, "{e}");
    assert!(last - first > 5_000_000_000, "6 s of run: {e}");
    assert!(e["stamps"].as_u64().unwrap() > 500, "{e}");
    assert_eq!(e["off_count"], 0, "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_foxglove_table_that_names_no_logger_is_refused_at_its_line() {
    let dir = std::env::temp_dir().join(format!("trocar-live-table-{}", std::process::id()));
    for (table, want) in [
        (
            "[foxglove]\nlogger = \"tracker\"\n",
            "logger = \"tracker\": the live view is served by a sink-logger instance; name one of: logger",
        ),
        (
            "[foxglove]\nlisten = \"localhost\"\n",
            "listen = \"localhost\": give an IP address and port",
        ),
    ] {
        let ws = common::workspace_copy(&dir, "lwa3-camera.toml", "table", &|t| t, table);
        let e = common::error_line(&["check", ws.to_str().unwrap()]);
        assert!(e.contains(want), "{e}");
        // At the key's line: the table is the file's last two lines.
        let lines = std::fs::read_to_string(&ws).unwrap().lines().count();
        assert!(e.contains(&format!(":{lines}:")), "{e} (line {lines})");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_live_address_is_refused_before_the_run() {
    let runs = std::env::temp_dir().join(format!("trocar-live-bad-{}", std::process::id()));
    let e = common::error_line(&[
        "run",
        "workspaces/lwa3-camera.toml",
        "-q",
        "--foxglove",
        "nonsense",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]);
    assert!(e.contains("live = \"nonsense\": give host:port"), "{e}");
    let _ = std::fs::remove_dir_all(&runs);
}
