//! What a run says as it goes and at its end: the CSV size warning, and
//! the loop counters named apart.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

mod common;
use common::{only_run_dir, trocar};

#[test]
fn a_logger_warns_once_when_its_csv_passes_the_threshold() {
    let runs = std::env::temp_dir().join(format!("trocar-csv-warn-{}", std::process::id()));
    let args = |duration: &'static str| {
        vec![
            "run".to_string(),
            "tests/fixtures/workspaces/csv-warn.toml".into(),
            "--duration".into(),
            duration.into(),
            "--runs-dir".into(),
            runs.to_str().unwrap().into(),
        ]
    };
    let run = |duration| {
        let a = args(duration);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let out = trocar(&a);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    // 1 s at 100 Hz: some 30 kB of joint states, past the 10 kB set: the
    // warning comes after 20 cycles, before the file is anywhere near it,
    // with an estimate of the final size.
    let stderr = run("1");
    assert_eq!(stderr.matches("passed 0 MB").count(), 0, "{stderr}");
    let warnings: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("the CSV files in"))
        .collect();
    assert_eq!(warnings.len(), 1, "one warning: {stderr}");
    assert!(
        warnings[0].contains("csv = false") && warnings[0].contains("csv_warn_mb"),
        "{stderr}"
    );
    assert!(
        warnings[0].contains("will reach about") && warnings[0].contains("(100 cycles;"),
        "{stderr}"
    );
    let estimate_mb: f64 = warnings[0]
        .split("will reach about ")
        .nth(1)
        .and_then(|r| r.split(" MB").next())
        .and_then(|v| v.parse().ok())
        .expect("an estimate in MB");
    let dir = only_run_dir(&runs);
    let csv: u64 = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.path().extension().is_some_and(|x| x == "csv"))
        .filter(|e| e.file_name() != "events.csv")
        .map(|e| e.metadata().unwrap().len())
        .sum();
    assert!(csv > 10_000, "{csv} bytes");
    // The estimate is the size written, within 20 %.
    #[allow(clippy::cast_precision_loss, reason = "test sizes")]
    let actual_mb = csv as f64 / 1e6;
    println!("csv_estimate_mb={estimate_mb} actual_mb={actual_mb}");
    assert!(
        (estimate_mb - actual_mb).abs() <= 0.2 * actual_mb,
        "{estimate_mb} vs {actual_mb}"
    );
    let _ = std::fs::remove_dir_all(&runs);
    // 0.02 s: two rows, well under; no warning.
    let stderr = run("0.02");
    assert!(!stderr.contains("the CSV files in"), "{stderr}");
    let _ = std::fs::remove_dir_all(&runs);
}

#[test]
fn the_wall_clock_summary_names_its_late_cycles_as_the_tracker_does_not() {
    let runs = std::env::temp_dir().join(format!("trocar-late-{}", std::process::id()));
    let out = trocar(&[
        "run",
        "workspaces/lwa3-camera.toml",
        "--realtime",
        "--duration",
        "3",
        "-q",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("cycles over their period"), "{stdout}");
    assert!(
        !stdout.contains(" overruns"),
        "one name per count: {stdout}"
    );
    assert!(stdout.contains("loop_late_periods"), "{stdout}");
    let _ = std::fs::remove_dir_all(&runs);
}
