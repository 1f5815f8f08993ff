//! `trocar experiment … --json`: the thesis experiments' documents and
//! their variants (setups, switches, readings, starts).
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

mod common;
use common::{error_line, trocar};

/// The §3.3 start.
fn rcm_start() -> [f64; 7] {
    [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]
}

#[test]
fn rcm_experiments_json() {
    let out = trocar(&["experiment", "rcm-interpolation", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["experiment"], "rcm-interpolation");
    assert_eq!(
        (&v["switch"], &v["reading"]),
        (&"same".into(), &"printed".into())
    );
    let variant = trocar(&[
        "experiment",
        "rcm-interpolation",
        "--json",
        "--n",
        "5",
        "--switch",
        "next",
        "--reading",
        "both-y",
    ]);
    assert!(variant.status.success());
    let w: serde_json::Value = serde_json::from_slice(&variant.stdout).expect("JSON");
    assert_eq!(
        (&w["switch"], &w["reading"]),
        (&"next".into(), &"both-y".into())
    );
    assert_eq!(w["x_d"], "x_rcm r_y(0.0872) r_y(0.61) t_z(0.05)");
    let bad = trocar(&["experiment", "rcm-interpolation", "--reading", "sideways"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("both-y"));
    let rows = v["rows"].as_array().unwrap();
    let ns: Vec<u64> = rows.iter().map(|r| r["n"].as_u64().unwrap()).collect();
    assert_eq!(ns, [0, 5, 10, 20, 50, 100]);
    for r in rows {
        for k in [
            "iterations",
            "max_error",
            "max_error_final",
            "max_rcm_error_mm",
            "final_error",
        ] {
            assert!(r[k].is_number(), "{k}");
        }
    }
    let dqr = trocar(&[
        "experiment",
        "controllers",
        "--json",
        "--setup",
        "dqr2013",
        "--max-time",
        "20",
    ]);
    assert!(
        dqr.status.success(),
        "{}",
        String::from_utf8_lossy(&dqr.stderr)
    );
    let d: serde_json::Value = serde_json::from_slice(&dqr.stdout).expect("JSON");
    assert_eq!(
        (&d["setup"], &d["robot"]),
        (&"dqr2013".into(), &"schunk-lwa3-dqr2013".into())
    );
    // pinv gets there at 16.7 s: the printed target is reachable on it.
    assert_eq!(d["target_reachable"], true);
    let both = trocar(&[
        "experiment",
        "controllers",
        "--setup",
        "dqr2013",
        "--robot",
        "x.toml",
    ]);
    assert!(!both.status.success(), "--setup and --robot conflict");
    let nearer = trocar(&["experiment", "helix", "--json", "--lwa3-start", "nearer"]);
    assert!(nearer.status.success());
    let w: serde_json::Value = serde_json::from_slice(&nearer.stdout).expect("JSON");
    assert_eq!(
        w["starts"][0],
        serde_json::json!([0.0, 0.7, 0.0, 0.85, 0.0, 1.45, 0.0])
    );
    assert_eq!(
        w["robots"][0]["iterations"], 4401,
        "the LWA3 completes from there"
    );
    let out = trocar(&["experiment", "helix", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["starts"][0], serde_json::json!(rcm_start()));
    for r in v["robots"].as_array().unwrap() {
        for k in [
            "max_tip_error_mm",
            "rms_tip_error_mm",
            "max_rcm_error_mm",
            "rms_rcm_error_mm",
        ] {
            assert!(r[k].is_number(), "{k}");
        }
    }
    let out = trocar(&["experiment", "target-task", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["experiment"], "target-task");
    assert!(v["completion_time_s"].is_number());
    let e = error_line(&["experiment", "target-task", "--start", "0,0,0"]);
    assert!(e.contains("--start") && e.contains("expected 7"), "{e}");
}
