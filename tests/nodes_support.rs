//! Helpers of the multi-process tests (tests/distributed.rs,
//! tests/authority.rs): the `trocar` binary, nodes of the three-node camera
//! workspace on loopback (plain with `--insecure`, or TLS with `--secure`),
//! their outputs and run directories, and the single-process reference.
#![allow(
    clippy::missing_panics_doc,
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "test support: a panic is a failed test"
)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::Duration;

use crate::plugins::built_plugins_dir;
use crate::repo_root;

/// The three-node camera workspace.
pub const WS: &str = "workspaces/lwa3-camera-3nodes.toml";

/// One multi-process test at a time: each starts three or more `trocar`
/// processes on the wall clock, and several at once on two cores starve
/// them into stale-command holds (the supervisor doing its job, but not
/// what these tests measure).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Holds the one-at-a-time lock of the multi-process tests.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
/// Its name (the second segment of its keys).
pub const NAME: &str = "lwa3-camera-3nodes";

/// The built `trocar` binary.
pub fn trocar() -> PathBuf {
    let p = built_plugins_dir().join("trocar");
    assert!(
        p.is_file(),
        "build the CLI first: cargo build --release --workspace"
    );
    p
}

/// A plain TCP endpoint on loopback.
#[must_use]
pub fn ep(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A QUIC endpoint (TLS 1.3 inside) on loopback: what secure runs use.
#[must_use]
pub fn quic(port: u16) -> String {
    format!("quic/127.0.0.1:{port}")
}

/// Starts `trocar run WS --bus zenoh --insecure` for `nodes` on plain TCP,
/// its output in `dir/<tag>.out`.
pub fn node(
    dir: &Path,
    tag: &str,
    nodes: &[&str],
    listen: Option<u16>,
    connect: &[u16],
    duration: f64,
) -> Child {
    node_with(dir, tag, nodes, listen, connect, duration, None)
}

/// As [`node`], or with `secure = Some(credentials)` on TLS with
/// `--secure` (one node per process).
pub fn node_with(
    dir: &Path,
    tag: &str,
    nodes: &[&str],
    listen: Option<u16>,
    connect: &[u16],
    duration: f64,
    secure: Option<&Path>,
) -> Child {
    let mut c = Command::new(trocar());
    c.arg("run")
        .arg(repo_root().join(WS))
        .args(["--bus", "zenoh", "-q", "--duration", &duration.to_string()])
        .arg("--runs-dir")
        .arg(dir.join(tag));
    let at: fn(u16) -> String = if let Some(d) = secure {
        c.arg("--secure").arg(d);
        quic
    } else {
        c.arg("--insecure");
        ep
    };
    for n in nodes {
        c.args(["--node", n]);
    }
    if let Some(p) = listen {
        c.args(["--listen", &at(p)]);
    }
    for p in connect {
        c.args(["--connect", &at(*p)]);
    }
    let out = std::fs::File::create(dir.join(format!("{tag}.out"))).unwrap();
    c.stdout(out.try_clone().unwrap()).stderr(out);
    c.spawn().unwrap()
}

/// Waits (up to 60 s) until `dir/<tag>.out` has a line containing `text`.
pub fn wait_for_line(dir: &Path, tag: &str, text: &str) {
    let start = std::time::Instant::now();
    loop {
        let out = std::fs::read_to_string(dir.join(format!("{tag}.out"))).unwrap_or_default();
        if out.contains(text) {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{tag} never printed {text:?}:\n{out}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for a node to end; asserts it succeeded; returns its output.
pub fn finish(mut c: Child, dir: &Path, tag: &str) -> String {
    let status = c.wait().unwrap();
    let out = std::fs::read_to_string(dir.join(format!("{tag}.out"))).unwrap();
    assert!(status.success(), "{tag} failed:\n{out}");
    out
}

/// The single run directory under `dir/<tag>`.
pub fn run_dir(dir: &Path, tag: &str) -> PathBuf {
    let mut d: Vec<PathBuf> = std::fs::read_dir(dir.join(tag))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(d.len(), 1, "{d:?}");
    d.pop().unwrap()
}

/// Waits until node `tag`'s arm stands still: the last 25 joint states its
/// logger has written (it flushes every 25 steps) move less than 1 µrad.
/// Returns the seconds waited. A fixed sleep would race the arm's
/// convergence on a loaded machine.
pub fn wait_until_still(dir: &Path, tag: &str, timeout: Duration) -> f64 {
    let start = std::time::Instant::now();
    loop {
        let run = std::fs::read_dir(dir.join(tag))
            .ok()
            .and_then(|mut d| d.next())
            .and_then(Result::ok)
            .map(|e| e.path());
        let still = run.and_then(|r| {
            let text = std::fs::read_to_string(r.join("camera_arm_driver.joint_state.csv")).ok()?;
            let rows: Vec<Vec<f64>> = text
                .lines()
                .skip(1)
                .filter_map(|l| {
                    l.split(',')
                        .map(|x| x.parse().ok())
                        .collect::<Option<Vec<f64>>>()
                })
                .filter(|v| v.len() >= 8)
                .collect();
            (rows.len() > 30).then(|| {
                rows[rows.len() - 25..]
                    .windows(2)
                    .flat_map(|w| {
                        w[0][1..8]
                            .iter()
                            .zip(&w[1][1..8])
                            .map(|(a, b)| (a - b).abs())
                    })
                    .fold(0.0, f64::max)
                    < 1e-6
            })
        });
        if still == Some(true) {
            return start.elapsed().as_secs_f64();
        }
        assert!(
            start.elapsed() < timeout,
            "{tag}'s arm did not come to rest in {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A logger CSV: header names and rows.
pub fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let head = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    (
        head,
        lines
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect(),
    )
}

/// The index of column `name`.
pub fn column(head: &[String], name: &str) -> usize {
    head.iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {head:?}"))
}

/// The tracker's last values of `names`, from a run directory.
pub fn tracker_last(dir: &Path, names: &[&str]) -> Vec<f64> {
    let (head, rows) = csv(&dir.join("tracker.metrics.csv"));
    let last = rows.last().unwrap();
    names
        .iter()
        .map(|n| last[column(&head, n)].parse().unwrap())
        .collect()
}

/// Joint positions from the driver's logged states: `(time s, q)`.
pub fn joint_states(dir: &Path) -> Vec<(f64, Vec<f64>)> {
    let (_, rows) = csv(&dir.join("camera_arm_driver.joint_state.csv"));
    rows.iter()
        .map(|r| {
            let v: Vec<f64> = r.iter().map(|x| x.parse().unwrap()).collect();
            (v[0], v[1..8].to_vec())
        })
        .collect()
}

/// The supervisor's transitions from a run's events.csv: `(time s, text)`.
pub fn transitions(dir: &Path) -> Vec<(f64, String)> {
    std::fs::read_to_string(dir.join("events.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.contains(",supervisor/"))
        .map(|l| {
            let (t, rest) = l.split_once(',').unwrap();
            (t.parse().unwrap(), rest.to_string())
        })
        .collect()
}

/// The largest joint motion from the first state in `[t0, t1)`, rad.
pub fn max_motion_after(states: &[(f64, Vec<f64>)], t0: f64, t1: f64) -> f64 {
    let window: Vec<&Vec<f64>> = states
        .iter()
        .filter(|(t, _)| *t >= t0 && *t < t1)
        .map(|(_, q)| q)
        .collect();
    let Some(base) = window.first() else {
        return 0.0;
    };
    window
        .iter()
        .flat_map(|q| q.iter().zip(base.iter()).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

/// The largest joint change between consecutive states, rad.
pub fn largest_step(states: &[(f64, Vec<f64>)]) -> f64 {
    states
        .windows(2)
        .flat_map(|w| w[0].1.iter().zip(&w[1].1).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

/// The tracker's last `names` of the workspace run in one process (on the
/// in-process bus, simulated clock), in `dir/single`.
pub fn single_process(dir: &Path, names: &[&str]) -> Vec<f64> {
    let single = Command::new(trocar())
        .arg("run")
        .arg(repo_root().join(WS))
        .args(["-q", "--runs-dir"])
        .arg(dir.join("single"))
        .output()
        .unwrap();
    assert!(
        single.status.success(),
        "{}",
        String::from_utf8_lossy(&single.stderr)
    );
    tracker_last(&run_dir(dir, "single"), names)
}

/// The tracker values the multi-process tests compare.
pub const TRACKED: [&str; 4] = ["rcm_error_max_m", "tip_x_m", "tip_y_m", "tip_z_m"];
