//! Command authority on a real network: the three-node camera workspace in
//! real processes on loopback, attacked by a Python `eclipse-zenoh` peer
//! (`tests/python/zenoh_attacker.py`). Secure (credentials of `trocar
//! secure init`, mutual TLS, access control from the graph): a peer without
//! a certificate, and one with another node's certificate, flood the
//! controller's joint-command key; `trocar safety` engages and resets with
//! a non-operator credential. Insecure (plain TCP): a peer replays the
//! controller's messages, stale, from an earlier run, as another sender and
//! without an envelope. Nothing of it moves the arm: the run is the one
//! without the attacker. Each test prints its figures on one line.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_precision_loss,
    reason = "tests: a panic is a failed test; figures are printed as floats"
)]

use std::path::Path;
use std::process::{Child, Command, Output};
use std::time::Duration;

use trocar_integration_tests::nodes::{
    NAME, TRACKED, WS, finish, node_with, quic, run_dir, serial, single_process, tracker_last,
    transitions, trocar, wait_for_line,
};
use trocar_integration_tests::plugins::{free_port, temp_dir};
use trocar_integration_tests::{python, repo_root};

/// The three nodes, `secure` or not, for `duration` s.
fn three(dir: &Path, secure: Option<&Path>, duration: f64) -> (Child, Child, Child, u16) {
    let (pr, pc) = (free_port(), free_port());
    let robot = node_with(dir, "robot", &["robot"], Some(pr), &[], duration, secure);
    let ctrl = node_with(
        dir,
        "controller",
        &["controller"],
        Some(pc),
        &[pr],
        duration,
        secure,
    );
    let console = node_with(
        dir,
        "console",
        &["console"],
        None,
        &[pr, pc],
        duration,
        secure,
    );
    (robot, ctrl, console, pr)
}

fn attacker(args: &[&str]) -> Child {
    Command::new(python())
        .arg(repo_root().join("tests/python/zenoh_attacker.py"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn report(c: Child) -> serde_json::Value {
    let out = c.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the attacker failed (pip install -r tests/requirements.txt installs eclipse-zenoh):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `trocar safety ACTION` against the robot's node, as `who`.
fn order(action: &str, creds: &Path, who: &str, port: u16) -> Output {
    Command::new(trocar())
        .args(["safety", action, "--workspace", NAME, "--secure"])
        .arg(creds)
        .args(["--as", who, "--connect", &quic(port)])
        .output()
        .unwrap()
}

/// How many messages on `key` the robot's node dropped (its run output).
fn dropped_on(out: &str, key: &str) -> u64 {
    out.lines()
        .find(|l| l.starts_with(&format!("{key}:")) && l.contains("dropped"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

struct Secure {
    out: String,
    tracked: Vec<f64>,
    transitions: usize,
    no_cert: serde_json::Value,
    other_cert: serde_json::Value,
}

fn attacked_secure_run(dir: &Path, creds: &Path) -> Secure {
    let (robot, ctrl, console, pr) = three(dir, Some(creds), 6.0);
    wait_for_line(dir, "robot", "every node is up");
    std::thread::sleep(Duration::from_millis(300));
    let key = format!("trocar/{NAME}/camera_controller/joint_command");
    let c = creds.to_str().unwrap();
    let ep = quic(pr);
    let no_cert = attacker(&[
        "--mode",
        "forge",
        "--key",
        &key,
        "--tls",
        c,
        "--connect",
        &ep,
    ]);
    let other_cert = attacker(&[
        "--mode",
        "forge",
        "--key",
        &key,
        "--tls",
        c,
        "--as",
        "console",
        "--connect",
        &ep,
    ]);
    let (no_cert, other_cert) = (report(no_cert), report(other_cert));
    let out = finish(robot, dir, "robot");
    finish(ctrl, dir, "controller");
    finish(console, dir, "console");
    let run = run_dir(dir, "robot");
    Secure {
        out,
        tracked: tracker_last(&run, &TRACKED[1..]),
        // The other nodes end with the run: the robot may see them go in
        // its last cycles. What counts is before that.
        transitions: transitions(&run)
            .iter()
            .filter(|(t, s)| *t < 5.5 && s.contains('→'))
            .count(),
        no_cert,
        other_cert,
    }
}

#[test]
fn without_the_bound_credential_nothing_moves_the_arm() {
    let _serial = serial();
    let dir = temp_dir("auth-secure");
    let creds = init(&dir);
    let reference = single_process(&dir, &TRACKED[1..]);
    let first = dir.join("first");
    std::fs::create_dir_all(&first).unwrap();
    let mut r = attacked_secure_run(&first, &creds);
    // When a peer joins, Zenoh may report the controller's liveliness token
    // gone for one cycle, and the supervisor holds the arm: safe, but not
    // the undisturbed run this test compares with. Repeated once, and said.
    if r.transitions != 2 {
        println!(
            "authority: a liveliness flap held the arm mid-run; repeating once:\n{}",
            r.out
        );
        let again = dir.join("again");
        std::fs::create_dir_all(&again).unwrap();
        r = attacked_secure_run(&again, &creds);
    }
    let key = format!("trocar/{NAME}/camera_controller/joint_command");
    let reached = dropped_on(&r.out, &key);
    let diff = max_diff(&reference, &r.tracked);
    println!(
        "authority secure: no_certificate sent={} links={} ; other_node_certificate(console as camera_controller) sent={} links={} ; reached_the_runtime={reached} accepted=0 tip_vs_undisturbed_max_diff_m={diff:.3e} supervisor_transitions={}",
        r.no_cert["sent"],
        r.no_cert["links"],
        r.other_cert["sent"],
        r.other_cert["links"],
        r.transitions
    );
    assert!(r.no_cert["sent"].as_u64().unwrap() > 100);
    assert_eq!(
        r.no_cert["links"], 0,
        "a peer without a certificate links to nobody"
    );
    assert!(r.other_cert["sent"].as_u64().unwrap() > 100);
    assert!(
        r.other_cert["links"].as_u64().unwrap() >= 1,
        "the console's certificate is a valid one: the access control, not TLS, stops it"
    );
    assert_eq!(
        reached, 0,
        "the access control stopped every forgery:\n{}",
        r.out
    );
    assert!(
        diff <= 1e-6,
        "the attacker changed the run: {:?} vs {reference:?}",
        r.tracked
    );
    assert!(r.out.contains(" 0 refused,"), "{}", r.out);
    // IDLE → READY → ENGAGED and nothing else.
    assert_eq!(r.transitions, 2, "{}", r.out);

    // The control: the same forgery on plain TCP (no credentials, no
    // access control) does move the arm — only authentication stops a
    // well-formed envelope that names the right sender.
    let open = dir.join("open");
    std::fs::create_dir_all(&open).unwrap();
    let (robot, ctrl, console, pr) = three(&open, None, 6.0);
    wait_for_line(&open, "robot", "every node is up");
    std::thread::sleep(Duration::from_millis(300));
    let forged = report(attacker(&[
        "--mode",
        "forge",
        "--key",
        &key,
        "--connect",
        &trocar_integration_tests::nodes::ep(pr),
    ]));
    let out = finish(robot, &open, "robot");
    finish(ctrl, &open, "controller");
    finish(console, &open, "console");
    let moved = max_diff(
        &reference,
        &tracker_last(&run_dir(&open, "robot"), &TRACKED[1..]),
    );
    // Accepted forgeries (a newer epoch than the controller's, sequence
    // numbers from 10^9) push the controller's own commands out as from an
    // earlier run: the forger had the arm.
    let displaced = dropped_on(&out, &key);
    println!(
        "authority control (insecure): forged sent={} controller_commands_displaced={displaced} tip_vs_undisturbed_at_end_m={moved:.3e}",
        forged["sent"]
    );
    assert!(
        displaced > 50,
        "without authentication the forgery must reach the supervisor:\n{out}"
    );
}

/// `trocar secure init WS --out creds`.
fn secure_init(creds: &Path) -> Output {
    Command::new(trocar())
        .args(["secure", "init"])
        .arg(repo_root().join(WS))
        .arg("--out")
        .arg(creds)
        .output()
        .unwrap()
}

fn init(dir: &Path) -> std::path::PathBuf {
    let creds = dir.join("creds");
    let o = secure_init(&creds);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    creds
}

/// Any node's credential e-stops; engage and reset from a node that is not
/// an operator are refused (no acknowledgement: the access control drops
/// them) and `trocar safety` fails saying so; the operator's reset and the
/// console's engage (the workspace lists it under operators) are obeyed.
#[test]
fn only_operators_engage_and_reset() {
    let _serial = serial();
    let dir = temp_dir("auth-orders");
    let creds = init(&dir);
    let (robot, ctrl, console, pr) = three(&dir, Some(&creds), 9.0);
    wait_for_line(&dir, "robot", "every node is up");
    std::thread::sleep(Duration::from_millis(1500));
    let steps = [
        ("estop", "controller", true),
        ("reset", "controller", false),
        ("engage", "controller", false),
        ("reset", "operator", true),
        ("engage", "console", true),
    ];
    let mut codes = Vec::new();
    for (action, who, ok) in steps {
        let o = order(action, &creds, who, pr);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        codes.push(format!(
            "{action}_as_{who}={}",
            o.status.code().unwrap_or(-1)
        ));
        assert_eq!(o.status.success(), ok, "{action} as {who}:\n{out}{err}");
        if ok {
            assert!(out.contains(&format!("{action} done")), "{out}");
        } else {
            assert!(err.contains("no supervisor acknowledged"), "{err}");
        }
    }
    let out = finish(robot, &dir, "robot");
    finish(ctrl, &dir, "controller");
    finish(console, &dir, "console");
    let timed = transitions(&run_dir(&dir, "robot"));
    let t: Vec<String> = timed.iter().map(|(_, s)| s.clone()).collect();
    let unauthorised = t
        .iter()
        .filter(|s| s.contains("(controller)") && (s.contains("reset") || s.contains("engage")))
        .count();
    println!(
        "authority orders: {} ; unauthorised engage/reset accepted={unauthorised} ; transitions={}",
        codes.join(" "),
        t.len()
    );
    assert_eq!(unauthorised, 0, "{t:#?}");
    let states: Vec<&str> = t.iter().filter_map(|s| s.split(',').nth(2)).collect();
    assert!(
        t.iter()
            .any(|s| s.contains("e-stop from trocar safety (controller)")),
        "{t:#?}"
    );
    assert!(
        t.iter()
            .any(|s| s.contains("reset by trocar safety (operator)")),
        "{t:#?}"
    );
    assert!(
        t.iter()
            .any(|s| s.contains("engaged by trocar safety (console)")),
        "{t:#?}"
    );
    // Engaged from then on (the other nodes end with the run: the robot
    // may see them go in its last cycles).
    let engaged_at = timed
        .iter()
        .find(|(_, s)| s.contains("engaged by trocar safety (console)"))
        .map(|(t, _)| *t)
        .unwrap();
    assert!(
        timed
            .iter()
            .all(|(t, s)| *t <= engaged_at || *t > 8.5 || !s.contains('→')),
        "{out}\n{states:?}"
    );
}

/// On plain TCP (no authentication: `--insecure`), a peer that hears the
/// controller's commands and sends them back — as they were, stale, from
/// an earlier run, as another sender, without an envelope — has none of
/// them accepted: each is dropped and counted, and the arm moves as
/// without it.
#[test]
fn replayed_and_stale_messages_are_dropped() {
    let _serial = serial();
    let dir = temp_dir("auth-replay");
    let reference = single_process(&dir, &TRACKED[1..]);
    let (robot, ctrl, console, pr) = three(&dir, None, 6.0);
    wait_for_line(&dir, "robot", "every node is up");
    let key = format!("trocar/{NAME}/camera_controller/joint_command");
    let a = report(attacker(&[
        "--mode",
        "replay",
        "--key",
        &key,
        "--connect",
        &trocar_integration_tests::nodes::ep(pr),
        "--capture",
        "0.5",
        "--seconds",
        "2",
        "--rate",
        "200",
    ]));
    let out = finish(robot, &dir, "robot");
    finish(ctrl, &dir, "controller");
    finish(console, &dir, "console");
    let got = tracker_last(&run_dir(&dir, "robot"), &TRACKED[1..]);
    let sent = a["sent"].as_u64().unwrap();
    let dropped = dropped_on(&out, &key);
    let diff = max_diff(&reference, &got);
    println!(
        "authority replay: captured={} replayed={} stale={} earlier_run={} other_sender={} no_envelope={} ; sent={sent} dropped={dropped} accepted={} tip_vs_undisturbed_max_diff_m={diff:.3e}",
        a["captured"],
        a["replayed"],
        a["stale"],
        a["earlier_run"],
        a["other_sender"],
        a["no_envelope"],
        sent.saturating_sub(dropped)
    );
    assert!(a["captured"].as_u64().unwrap() > 5, "{a}");
    assert!(sent >= 250, "{a}");
    assert_eq!(
        dropped, sent,
        "every replayed or stale message dropped:\n{out}"
    );
    assert!(diff <= 1e-6, "{got:?} vs {reference:?}");
}

/// `trocar secure init`: a CA and one credential per node plus `operator`,
/// each certificate verified by OpenSSL against the CA and named by its
/// node; keys readable by their owner only; nothing overwritten. `trocar
/// secure acl`: each node may put only its own instances' keys.
#[test]
fn credentials_and_the_access_control_follow_the_workspace() {
    let dir = temp_dir("auth-init");
    let creds = init(&dir);
    for who in ["console", "controller", "robot", "operator"] {
        let cert = creds.join(format!("{who}.pem"));
        let v = Command::new("openssl")
            .args(["verify", "-CAfile"])
            .arg(creds.join("ca.pem"))
            .arg(&cert)
            .output()
            .expect("openssl is installed (scripts/test installs it)");
        assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stdout));
        let subject = Command::new("openssl")
            .args(["x509", "-noout", "-subject", "-in"])
            .arg(&cert)
            .output()
            .unwrap();
        let subject = String::from_utf8_lossy(&subject.stdout).to_string();
        assert!(subject.contains(&format!("CN = {who}")), "{subject}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(creds.join(format!("{who}.key")))
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o077, 0, "{who}.key is {mode:o}");
        }
    }
    let before = std::fs::read(creds.join("robot.key")).unwrap();
    let again = secure_init(&creds);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("never overwritten"));
    assert_eq!(std::fs::read(creds.join("robot.key")).unwrap(), before);

    let acl = Command::new(trocar())
        .args(["secure", "acl"])
        .arg(repo_root().join(WS))
        .output()
        .unwrap();
    assert!(acl.status.success());
    let acl: serde_json::Value = serde_json::from_slice(&acl.stdout).unwrap();
    let rule = |id: &str| -> Vec<String> {
        acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == id)
            .unwrap_or_else(|| panic!("no rule {id}"))["key_exprs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k.as_str().unwrap().to_string())
            .collect()
    };
    let ctl = rule("controller-sends");
    let con = rule("console-sends");
    println!("authority acl: controller may put {ctl:?}; console may put {con:?}");
    // Its own outputs, and its plugins' log lines (text for a logger,
    // which no supervisor reads).
    let prefix = format!("trocar/{NAME}/camera_controller/");
    let log = format!("trocar/{NAME}/supervisor/log");
    assert!(
        !ctl.is_empty() && ctl.iter().all(|k| k.starts_with(&prefix) || *k == log),
        "{ctl:?}"
    );
    assert!(
        con.iter()
            .all(|k| k.starts_with(&format!("trocar/{NAME}/surgeon/")) || *k == log),
        "{con:?}"
    );
    assert_eq!(acl["default_permission"], "deny");
    let policy = |who: &str| -> Vec<String> {
        acl["policies"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["subjects"][0] == who)
            .unwrap()["rules"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_str().unwrap().to_string())
            .collect()
    };
    assert!(policy("operator").contains(&"operators-order".to_string()));
    assert!(policy("console").contains(&"operators-order".to_string()));
    assert!(!policy("controller").contains(&"operators-order".to_string()));
    assert!(!policy("robot").contains(&"operators-order".to_string()));
}

/// A Zenoh run without credentials is refused unless `--insecure`; a
/// secure run needs TLS endpoints and one node per process.
#[test]
fn a_zenoh_run_without_credentials_is_refused() {
    let dir = temp_dir("auth-refuse");
    let creds = init(&dir);
    let run = |extra: &[&str]| {
        let o = Command::new(trocar())
            .arg("run")
            .arg(repo_root().join(WS))
            .args(["--bus", "zenoh", "--wait", "0", "--runs-dir"])
            .arg(dir.join("runs"))
            .args(extra)
            .output()
            .unwrap();
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let c = creds.to_str().unwrap();
    let plain = run(&["--node", "robot", "--listen", "tcp/127.0.0.1:1"]);
    assert!(
        plain.contains("needs credentials") && plain.contains("trocar secure init"),
        "{plain}"
    );
    let tcp = run(&[
        "--node",
        "robot",
        "--secure",
        c,
        "--listen",
        "tcp/127.0.0.1:1",
    ]);
    assert!(tcp.contains("a secure run uses QUIC endpoints"), "{tcp}");
    let two = run(&["--node", "robot", "--node", "console", "--secure", c]);
    assert!(
        two.contains("which credential") || two.contains("one node per process"),
        "{two}"
    );
    let both = run(&["--node", "robot", "--secure", c, "--insecure"]);
    assert!(both.contains("choose one"), "{both}");
    let missing = run(&["--node", "robot", "--secure", "/nonexistent-creds"]);
    assert!(missing.contains("no such credential"), "{missing}");
    assert!(
        !dir.join("runs").exists(),
        "nothing was run, no run directory made"
    );
}

/// `trocar echo` on a secure run: the operator's credential reads the
/// driver's joint states; the same-named credential of another CA (another
/// `trocar secure init`) reads nothing, and the command says so.
#[test]
fn only_the_workspace_credentials_read_it_from_the_terminal() {
    let _serial = serial();
    let dir = temp_dir("auth-echo");
    let creds = init(&dir);
    let other = dir.join("other-ca");
    assert!(secure_init(&other).status.success());
    let (robot, ctrl, console, pr) = three(&dir, Some(&creds), 6.0);
    wait_for_line(&dir, "robot", "every node is up");
    let echo = |c: &Path| {
        Command::new(trocar())
            .args(["echo", "camera_arm_driver/joint_state", "--workspace", NAME])
            .args(["--count", "2", "--duration", "3", "--json", "--secure"])
            .arg(c)
            .args(["--connect", &quic(pr)])
            .output()
            .unwrap()
    };
    let ours = echo(&creds);
    let theirs = echo(&other);
    finish(robot, &dir, "robot");
    finish(ctrl, &dir, "controller");
    finish(console, &dir, "console");
    assert!(
        ours.status.success(),
        "{}",
        String::from_utf8_lossy(&ours.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&ours.stdout).lines().count(), 2);
    assert_eq!(theirs.status.code(), Some(1));
    assert!(
        theirs.stdout.is_empty(),
        "another CA's credential read the run"
    );
    assert!(
        String::from_utf8_lossy(&theirs.stderr).contains("nothing decodable"),
        "{}",
        String::from_utf8_lossy(&theirs.stderr)
    );
    println!("secure_echo operator=2 messages other_ca=0 messages");
}
