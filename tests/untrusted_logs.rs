//! A forged log given to `trocar replay` is harmless: a shared library in
//! its workspace's `plugin_dirs` (one that acts the moment it is loaded,
//! before any ABI check) is not loaded unless `--trust-log`, and a logger
//! `dir` that leaves the run directory is refused before anything runs.
//! The logs are forged from a real run with the PyPI `mcap` package. Each
//! test prints its figures on one line.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use trocar_integration_tests::nodes::trocar;
use trocar_integration_tests::plugins::{build_c_plugin, temp_dir};
use trocar_integration_tests::{python, repo_root};

/// A real run of the main job; its `run.mcap`.
fn real_log(dir: &Path) -> PathBuf {
    let o = Command::new(trocar())
        .arg("run")
        .arg(repo_root().join("workspaces/lwa3-camera.toml"))
        .args(["-q", "--duration", "1", "--runs-dir"])
        .arg(dir.join("runs"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    run.join("run.mcap")
}

fn forge(src: &Path, dst: &Path, args: &[&str]) {
    let st = Command::new(python())
        .arg(repo_root().join("tests/python/mcap_forge.py"))
        .arg(src)
        .arg(dst)
        .args(args)
        .status()
        .unwrap();
    assert!(st.success(), "mcap_forge.py (pip install mcap)");
}

fn replay(log: &Path, out: &Path, marker: &Path, extra: &[&str]) -> Output {
    Command::new(trocar())
        .arg("replay")
        .arg(log)
        .arg("--out")
        .arg(out)
        .args(extra)
        .env("TROCAR_TEST_LOAD_MARKER", marker)
        .output()
        .unwrap()
}

/// Every file under `dir`.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn a_forged_logs_plugin_is_not_loaded_and_nothing_is_written_outside() {
    let dir = temp_dir("forged-log");
    let log = real_log(&dir);
    // The forged log's "plugin": the file name of a plugin the workspace
    // uses, which acts as soon as it is loaded.
    let evil = dir.join("evil");
    std::fs::create_dir_all(&evil).unwrap();
    build_c_plugin(
        &repo_root().join("tests/plugins/c/load_marker.c"),
        "input-script",
        &evil,
    );
    let forged = dir.join("forged.mcap");
    forge(&log, &forged, &["--plugin-dir", evil.to_str().unwrap()]);
    let marker = dir.join("loaded.marker");

    let out = dir.join("replay");
    let o = replay(&forged, &out, &marker, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    let loaded = u32::from(marker.exists());
    assert!(
        o.status.success(),
        "the replay runs with the installed plugins:\n{err}"
    );
    assert!(
        err.contains("plugins load only from the installed directories"),
        "{err}"
    );

    // With --trust-log the same log's library is loaded: the test can tell.
    let trusted = replay(&forged, &dir.join("trusted"), &marker, &["--trust-log"]);
    let loaded_trusted = u32::from(marker.exists());

    // A logger dir that leaves the run directory (over another run's log).
    let victim = dir.join("victim-run");
    std::fs::create_dir_all(&victim).unwrap();
    std::fs::write(victim.join("run.mcap"), b"another run's log").unwrap();
    let escaping = dir.join("escaping.mcap");
    forge(&log, &escaping, &["--logger-dir", "../../../victim-run"]);
    let before: Vec<PathBuf> = files(&dir);
    let out2 = dir.join("replay2");
    let o2 = replay(&escaping, &out2, &marker, &[]);
    let err2 = String::from_utf8_lossy(&o2.stderr);
    let outside: Vec<PathBuf> = files(&dir)
        .into_iter()
        .filter(|f| !before.contains(f) && !f.starts_with(&out2))
        .collect();
    println!(
        "untrusted_logs forged_plugin_loaded={loaded} (with --trust-log: {loaded_trusted}) escaping_logger_dir_refused={} files_written_outside_the_run_directory={} victim_intact={}",
        !o2.status.success(),
        outside.len(),
        std::fs::read(victim.join("run.mcap")).unwrap() == b"another run's log"
    );
    assert_eq!(loaded, 0, "the forged log's library was loaded");
    assert_eq!(
        loaded_trusted,
        1,
        "with --trust-log the log's plugin_dirs are used:\n{}",
        String::from_utf8_lossy(&trusted.stderr)
    );
    assert!(!o2.status.success());
    assert!(err2.contains("leaves the run directory"), "{err2}");
    assert!(outside.is_empty(), "{outside:?}");
    assert_eq!(
        std::fs::read(victim.join("run.mcap")).unwrap(),
        b"another run's log"
    );
}

/// Runs the main job with its logger marked `safety = true` (and
/// `required = true` when asked) under a 100 KiB file-size limit (as a full
/// disk would: writes past it fail); returns the exit status and output.
fn run_with_full_disk(dir: &Path, required: bool) -> (bool, String) {
    run_with_file_limit(dir, required, "queue = 1\ncompression = \"none\"", 100)
}

/// As [`run_with_full_disk`], with `extra` logger configuration and a run
/// of `duration` cycles.
fn run_with_file_limit(dir: &Path, required: bool, extra: &str, duration: u32) -> (bool, String) {
    let robots = repo_root().join("workspaces/robots");
    let text = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera.toml"))
        .unwrap()
        .replace("\"robots/", &format!("\"{}/", robots.display()))
        .replace(
            "plugin = \"sink-logger\"",
            "plugin = \"sink-logger\"\nsafety = true",
        )
        .replace(
            "frames_from = \"in0\"",
            // queue = 1: on the simulated clock the loop then waits for each
            // write, so the failure shows in the step after it, every run;
            // uncompressed, so that the run's log passes the limit.
            &format!("frames_from = \"in0\"\nrequired = {required}\n{extra}"),
        );
    let tag = format!("{required}-{}", extra.len());
    let ws = dir.join(format!("ws-{tag}.toml"));
    std::fs::write(&ws, text).unwrap();
    // SIGXFSZ ignored: a write past the limit fails with EFBIG, as on a
    // full disk, instead of killing the process.
    let o = Command::new("bash")
        .arg("-c")
        .arg(
            r#"trap '' XFSZ; ulimit -f 100; exec "$0" run "$1" -q --runs-dir "$2" --duration "$3""#,
        )
        .arg(trocar())
        .arg(&ws)
        .arg(dir.join(format!("runs-{tag}")))
        .arg(duration.to_string())
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

/// A logger that cannot write (a full disk, here a file-size limit): with
/// `required = true` (and `safety = true`) it faults and its robot goes to
/// HOLD; without, the MCAP ends with a warning and the run goes on.
#[test]
fn a_required_logger_that_cannot_write_holds_its_robot() {
    let dir = temp_dir("full-disk");
    let (ok, out) = run_with_full_disk(&dir, true);
    let held = out.contains("ENGAGED → HOLD: safety instance logger faulted (cannot write");
    let (ok_optional, out_optional) = run_with_full_disk(&dir, false);
    println!(
        "full_disk required: run_failed={} robot_held={held} ; not required: run_ok={ok_optional} warned={}",
        !ok,
        out_optional.contains("the MCAP log ends here, the run goes on")
    );
    assert!(!ok, "{out}");
    assert!(held, "{out}");
    assert!(out.contains("HOLD at the end"), "{out}");
    assert!(ok_optional, "{out_optional}");
    assert!(
        out_optional.contains("the MCAP log ends here, the run goes on"),
        "{out_optional}"
    );
    assert!(!out_optional.contains("→ HOLD"), "{out_optional}");
}

/// The CSV files are written by their own thread: when it cannot write
/// (the file-size limit, as a full disk), a required logger faults and
/// holds its robot, and an optional one ends its CSV files with a warning.
#[test]
fn a_required_logger_whose_csv_cannot_be_written_holds_its_robot() {
    let dir = temp_dir("full-disk-csv");
    // No MCAP: only the CSV files (the joint states' passes 100 KiB after
    // some 400 cycles); a short queue keeps the loop within a few cycles
    // of the writer, so the failure shows while the run goes on.
    let csv_only = "mcap = false\nqueue = 16";
    let (ok, out) = run_with_file_limit(&dir, true, csv_only, 1000);
    assert!(!ok, "{out}");
    assert!(
        out.contains("ENGAGED → HOLD: safety instance logger faulted (cannot write a CSV file"),
        "{out}"
    );
    let (ok_optional, out_optional) = run_with_file_limit(&dir, false, csv_only, 1000);
    assert!(ok_optional, "{out_optional}");
    assert!(
        out_optional.contains("the CSV files end here, the run goes on"),
        "{out_optional}"
    );
    assert!(!out_optional.contains("→ HOLD"), "{out_optional}");
}
