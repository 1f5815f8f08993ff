//! Plugins' log lines in the run's MCAP: `supervisor/log` bound to the
//! logger gives `foxglove.Log` messages on `/log` with the run's clock,
//! each line once, read back with the PyPI `mcap` reader and checked
//! against their schema with PyPI `jsonschema`; the terminal shows the
//! level `TROCAR_LOG` sets. Across nodes, a node hears the lines of the
//! instances that run elsewhere, never a forged line for one of its own,
//! and does not send back what it heard.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::sync::{Arc, Mutex};

use serde_json::Value;
use trocar_integration_tests::plugins::{
    build_c_plugin_with, built_plugins_dir, temp_dir, write_workspace,
};
use trocar_integration_tests::{python, repo_root};
use trocar_msg::{Envelope, Log, LogLevel, LogLine, Message};
use trocar_runtime::distributed::{Incoming, Remote, plan};
use trocar_runtime::{RunOptions, Workspace, check, prepare_node};

/// The lines of one step that reach the log (the runtime's limit).
const PER_STEP: usize = 32;

fn shipped(name: &str) -> String {
    let robots = repo_root().join("workspaces/robots");
    std::fs::read_to_string(repo_root().join("workspaces").join(name))
        .unwrap()
        .replace("\"robots/", &format!("\"{}/", robots.display()))
}

/// Every message on `/log` of an MCAP, each checked against its schema.
fn log_of(mcap: &Path) -> Vec<Value> {
    let out = Command::new(python())
        .arg(repo_root().join("tests/python/mcap_check.py"))
        .arg(mcap)
        .arg("log")
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "mcap_check.py log: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice::<Vec<Value>>(&out.stdout).unwrap()
}

fn by<'a>(log: &'a [Value], name: &str) -> Vec<&'a Value> {
    log.iter().filter(|m| m["data"]["name"] == name).collect()
}

#[test]
fn plugin_log_lines_reach_the_mcap_once_each_on_the_run_clock() {
    let dir = temp_dir("plugin-logs");
    build_c_plugin_with(
        &repo_root().join("tests/plugins/c/watchdog.c"),
        "watchdog",
        &dir,
        &["-DFAULT_AT=31".to_string(), "-DCHATTY".to_string()],
    );
    // The main workspace (1 Hz, simulated), a chatty watchdog added.
    let text = shipped("lwa3-camera.toml").replace(
        "name = \"lwa3-camera\"",
        &format!(
            "name = \"lwa3-camera\"\nplugin_dirs = [\"{}\"]",
            dir.display()
        ),
    ) + "
[[instances]]
name = \"watchdog\"
plugin = \"watchdog\"

[[bindings]]
from = \"camera_arm_driver/joint_state\"
to = \"watchdog/joint_state\"
";
    let ws = write_workspace(&dir, "ws.toml", &text);
    let runs = dir.join("runs");
    let out = Command::new(built_plugins_dir().join("trocar"))
        .args([
            "run",
            ws.to_str().unwrap(),
            "--duration",
            "40",
            "--runs-dir",
        ])
        .arg(&runs)
        .env("TROCAR_LOG", "warn")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let run = std::fs::read_dir(&runs)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let log = log_of(&run.join("run.mcap"));
    let wd = by(&log, "watchdog");
    let text_of = |m: &Value| m["data"]["message"].as_str().unwrap().to_string();
    // The instance's lines (its fault event has the same name: apart).
    let lines: Vec<&Value> = wd
        .iter()
        .copied()
        .filter(|m| !text_of(m).starts_with("fault: "))
        .collect();
    let steps: Vec<String> = lines
        .iter()
        .map(|m| text_of(m))
        .filter(|t| t.starts_with("step "))
        .collect();
    let bursts = lines
        .iter()
        .filter(|m| text_of(m).starts_with("burst "))
        .count();
    println!(
        "plugin_logs: /log messages {} (watchdog {}), step lines {}, burst lines kept {bursts}, exit {:?}",
        log.len(),
        wd.len(),
        steps.len(),
        out.status.code()
    );
    // Every step's line once, in order, stamped with its step's time.
    let expect: Vec<String> = (1..=31).map(|k| format!("step {k}")).collect();
    assert_eq!(steps, expect, "each step's line once, in order");
    for m in &lines {
        let t = text_of(m);
        if let Some(k) = t.strip_prefix("step ") {
            let k: u64 = k.parse().unwrap();
            assert_eq!(m["log_time"], (k - 1) * 1_000_000_000, "{t}");
            assert_eq!(m["data"]["timestamp"]["sec"], k - 1, "{t}");
            assert_eq!(m["data"]["timestamp"]["nsec"], 0, "{t}");
            assert_eq!(m["data"]["level"], 2, "{t}: INFO");
        }
        assert_eq!(m["schema"], "foxglove.Log");
        assert_eq!(m["encoding"], "json");
    }
    // The warning as written (quotes kept), at step 5 (t = 4 s).
    let warn: Vec<&&Value> = lines
        .iter()
        .filter(|m| text_of(m) == "joint 2 \"close\" to its limit")
        .collect();
    assert_eq!(warn.len(), 1);
    assert_eq!(warn[0]["data"]["level"], 3, "WARNING");
    assert_eq!(warn[0]["log_time"], 4_000_000_000_u64);
    // Step 7 logged 41 lines: 32 reach the log, then one line says so.
    assert_eq!(bursts, PER_STEP - 1);
    let cut: Vec<&&Value> = lines
        .iter()
        .filter(|m| text_of(m).starts_with("9 more lines of this step"))
        .collect();
    assert_eq!(cut.len(), 1, "{lines:?}");
    assert_eq!(cut[0]["log_time"], 6_000_000_000_u64);
    // The fault: its reason as the plugin gave it (FATAL), at step 31, and
    // the runtime's fault event beside it (ERROR).
    let fatal: Vec<&&Value> = lines.iter().filter(|m| m["data"]["level"] == 5).collect();
    assert_eq!(fatal.len(), 1);
    assert_eq!(
        text_of(fatal[0]),
        "watchdog: the joint state looks wrong (test fault)"
    );
    assert_eq!(fatal[0]["log_time"], 30_000_000_000_u64);
    assert_eq!(lines.len(), 31 + 1 + (PER_STEP - 1) + 1 + 1);
    let event = wd
        .iter()
        .find(|m| text_of(m).starts_with("fault: "))
        .unwrap();
    assert_eq!(event["data"]["level"], 4);
    assert_eq!(event["log_time"], 30_000_000_000_u64);
    // The CSV: one row per line, the same lines.
    let csv = std::fs::read_to_string(run.join("supervisor.log.csv")).unwrap();
    let mut rows = csv.lines();
    assert_eq!(rows.next(), Some("time_s,level,source,text"));
    let rows: Vec<&str> = rows.collect();
    assert_eq!(rows.len(), lines.len(), "{csv}");
    assert!(
        rows.contains(&"4.0,warn,watchdog,\"joint 2 'close' to its limit\""),
        "{csv}"
    );
    assert!(rows.contains(&"0.0,info,watchdog,\"step 1\""), "{csv}");
    // The terminal: warnings and above, as TROCAR_LOG=warn says.
    assert!(err.contains("joint 2 \"close\" to its limit"), "{err}");
    assert!(!err.contains("step 3"), "info is below warn: {err}");
    assert!(!err.contains("burst 1"), "{err}");
}

/// The three-arm room without its console node; a test double of the
/// network plays the console's log lines and forgeries on
/// `supervisor/log`, and records what the room sends there.
struct Console {
    cycle: u64,
    seq: u64,
    sent_log: Arc<Mutex<Vec<Vec<u8>>>>,
}

const T0_NS: u64 = 10_000_000_000;
const DT_NS: u64 = 10_000_000;

fn line(seq: u64, source: &str, text: String) -> LogLine {
    LogLine {
        seq,
        time_ns: (seq - 1) * DT_NS,
        level: LogLevel::Info,
        source: source.into(),
        text,
    }
}

impl Remote for Console {
    fn publish(&mut self, key: &str, bytes: &[u8], _: &[u8]) {
        if key.ends_with("/supervisor/log") {
            self.sent_log.lock().unwrap().push(bytes.to_vec());
        }
    }
    fn poll(&mut self, out: &mut Vec<Incoming>) {
        let c = self.cycle;
        self.cycle += 1;
        // Odd cycles: bytes that are no message. Even cycles: the console's
        // window (this cycle's line and the last one's, as a runtime sends
        // it) with forged lines among them.
        let bytes = if c % 2 == 1 {
            b"TRxxxxnot a log".to_vec()
        } else {
            let mut lines = vec![];
            if c > 0 {
                lines.push(line(c, "left_hand", format!("left says {}", c - 1)));
            }
            lines.push(line(c + 1, "left_hand", format!("left says {c}")));
            lines.push(line(1000 + c, "camera_controller", "forged".into()));
            lines.push(line(1 + c, "nobody", "forged".into()));
            Log {
                time_ns: c * DT_NS,
                lines,
            }
            .encode()
        };
        self.seq += 1;
        let e = Envelope {
            node: "console".into(),
            instance: "supervisor".into(),
            epoch_ns: T0_NS,
            seq: self.seq,
            sent_ns: T0_NS + c * DT_NS,
        };
        out.push(Incoming {
            key: "trocar/or-three-arms/supervisor/log".into(),
            bytes,
            envelope: Some(e.encode()),
        });
    }
    fn liveliness(&mut self, _: &mut Vec<(String, bool)>) {}
    fn now_ns(&self) -> u64 {
        T0_NS + self.cycle * DT_NS
    }
}

#[test]
fn a_node_hears_the_log_of_the_others_and_refuses_forged_lines() {
    let dir = temp_dir("plugin-logs-nodes");
    // The logger on the controllers' node, so that this process writes it.
    let text = shipped("or-three-arms.toml").replace(
        "name = \"logger\"\nplugin = \"sink-logger\"\nnode = \"console\"",
        "name = \"logger\"\nplugin = \"sink-logger\"\nnode = \"controllers\"",
    );
    assert!(text.contains("plugin = \"sink-logger\"\nnode = \"controllers\"\n"));
    let ws = write_workspace(&dir, "or.toml", &text);
    let checked = check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}"));
    let nodes: Vec<String> = ["camera", "left", "right", "controllers"]
        .map(String::from)
        .to_vec();
    let p = plan(&checked, &nodes).unwrap();
    let log_key = "trocar/or-three-arms/supervisor/log".to_string();
    assert!(p.subscribe.iter().any(|(k, _)| *k == log_key));
    assert!(p.publish.contains(&log_key));
    let run_dir = dir.join("run");
    let mut prepared = prepare_node(checked, &run_dir, &p).unwrap();
    let sent_log = Arc::new(Mutex::new(Vec::new()));
    prepared.attach(Box::new(Console {
        cycle: 0,
        seq: 0,
        sent_log: Arc::clone(&sent_log),
    }));
    let mut o = RunOptions::new(run_dir.clone());
    o.duration_s = Some(2.0);
    let report = prepared.run(&o, |_| {});
    let log = log_of(&run_dir.join("run.mcap"));
    let left: Vec<String> = by(&log, "left_hand")
        .iter()
        .map(|m| m["data"]["message"].as_str().unwrap().to_string())
        .collect();
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for l in &left {
        *counts.entry(l.as_str()).or_default() += 1;
    }
    let dropped = report.dropped.get(&log_key).map_or(0, |d| d.0);
    let sent = sent_log.lock().unwrap().clone();
    let echoed = sent
        .iter()
        .filter_map(|b| Log::decode(b).ok())
        .flat_map(|m| m.lines)
        .filter(|l| l.source == "left_hand" || l.source == "nobody")
        .count();
    println!(
        "plugin_logs nodes: cycles {} left_hand lines {} (distinct {}), forged in the MCAP {}, dropped on {log_key} {dropped}, windows sent {} echoed lines {echoed}",
        report.cycles,
        left.len(),
        counts.len(),
        by(&log, "camera_controller").len() + by(&log, "nobody").len(),
        sent.len()
    );
    // Every console line once, though each came twice, garbage between.
    assert!(counts.values().all(|n| *n == 1), "{counts:?}");
    let n = left.len() as u64;
    assert!(n + 2 >= report.cycles, "{n} of {} cycles", report.cycles);
    let expect: Vec<String> = (0..n).map(|c| format!("left says {c}")).collect();
    assert_eq!(left, expect);
    // Nothing forged in the log, and each refusal counted: two forged
    // lines a window, one undecodable message every other cycle.
    assert!(by(&log, "camera_controller").is_empty());
    assert!(by(&log, "nobody").is_empty());
    assert!(dropped >= report.cycles * 3 / 2 - 3, "{dropped}");
    // What the node sends is its own: nothing it heard goes back out.
    assert_eq!(echoed, 0);
}
