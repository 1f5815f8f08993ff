//! The OpenIGTLink bridge against PyPI's `pyigtl`, an independent
//! implementation, as server and as client; and the attacks a bridge must
//! survive: corrupted CRCs, truncated headers, a 100 MB body announced,
//! an unknown header version, a content of the wrong size — each refused
//! and counted, none crashing or blocking, the stream going on where it
//! can.

#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::cast_possible_truncation,
    reason = "tests: a panic is a failed test"
)]

use std::io::Write;
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use trocar_igtl::{Connection, Content, Error, Header, Image, Limits, Message};
use trocar_integration_tests::{python, repo_root};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn peer(args: &[&str]) -> Child {
    Command::new(python())
        .arg(repo_root().join("tests/python/igtl_peer.py"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs")
}

/// Connects to a server that is starting up.
fn connect(port: u16) -> Connection {
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        match Connection::connect(
            &format!("127.0.0.1:{port}"),
            Duration::from_secs(1),
            Limits::default(),
        ) {
            Ok(c) => return c,
            Err(e) if Instant::now() < deadline => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("no server on {port}: {e}"),
        }
    }
}

#[test]
fn trocar_receives_pyigtls_transform_position_string_and_image() {
    let port = free_port();
    let mut child = peer(&["server", &port.to_string()]);
    let mut c = connect(port);
    let mut got = std::collections::BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while got.len() < 4 && Instant::now() < deadline {
        if let Some(m) = c.receive().expect("a valid stream") {
            got.entry(m.device.clone()).or_insert(m);
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(got.len(), 4, "{:?}", got.keys().collect::<Vec<_>>());
    let t = &got["StylusToTracker"];
    assert_eq!(t.version, 2, "pyigtl sent header version 2");
    let Content::Transform(m) = &t.content else {
        panic!("{t:?}")
    };
    let (c3, s3) = (0.3f32.cos(), 0.3f32.sin());
    let want = [
        [c3, -s3, 0.0, 12.5],
        [s3, c3, 0.0, -40.25],
        [0.0, 0.0, 1.0, 300.0],
    ];
    for (r, w) in m.iter().zip(&want) {
        for (x, y) in r.iter().zip(w) {
            assert!((x - y).abs() < 1e-6, "{m:?}");
        }
    }
    assert!(
        (t.timestamp - 1_700_000_000.25).abs() < 1e-6,
        "{}",
        t.timestamp
    );
    let meta: Vec<(String, String)> = t
        .metadata
        .iter()
        .map(|(k, _, v)| (k.clone(), String::from_utf8_lossy(v).into_owned()))
        .collect();
    assert!(meta.contains(&("Unit".into(), "mm".into())), "{meta:?}");
    let Content::Position {
        position,
        quaternion,
    } = &got["Needle"].content
    else {
        panic!()
    };
    assert_eq!(*position, [1.5, 2.5, 3.5]);
    assert_eq!(*quaternion, [0.0, 0.0, 0.6, 0.8]);
    let Content::Text { text, .. } = &got["Text"].content else {
        panic!()
    };
    assert_eq!(text, "hello trocar");
    let Content::Image(im) = &got["Image"].content else {
        panic!()
    };
    assert_eq!(im.size, [4, 6, 1]);
    assert_eq!(im.data, (0..24u8).collect::<Vec<_>>());
    println!(
        "igtl_from_pyigtl received={} refused={}",
        c.stats().received,
        c.stats().refused
    );
    assert_eq!(c.stats().refused, 0);
}

#[test]
fn pyigtl_receives_trocars_transform_string_and_image() {
    let server = trocar_igtl::Server::bind("127.0.0.1:0", Limits::default()).expect("listen");
    let port = server.local_addr().unwrap().port();
    let child = peer(&["client", &port.to_string(), "3"]);
    let mut c = server.accept().expect("pyigtl connects");
    let mut t = Message::new(
        "EndoscopeToRobot",
        1_700_000_123.5,
        Content::Transform([
            [0.0, -1.0, 0.0, 100.0],
            [1.0, 0.0, 0.0, -20.0],
            [0.0, 0.0, 1.0, 5.5],
        ]),
    );
    t.version = 2;
    t.metadata = vec![("Robot".into(), 3, b"camera_arm".to_vec())];
    let s = Message::new(
        "Status",
        0.0,
        Content::Text {
            encoding: 3,
            text: "ENGAGED".into(),
        },
    );
    let im = Message::new(
        "Endoscope",
        0.0,
        Content::Image(Image {
            components: 3,
            scalar_type: 3,
            endian: 2,
            coordinates: 1,
            size: [8, 4, 1],
            matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            data: (0..96u8).collect(),
        }),
    );
    // Sent until pyigtl has all three and hangs up (a broken pipe then).
    'send: for _ in 0..100 {
        for m in [&t, &s, &im] {
            if c.send(m).is_err() {
                break 'send;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().expect("pyigtl ends");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let seen: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let by = |d: &str| {
        seen.iter()
            .find(|v| v["device"] == d)
            .unwrap_or_else(|| panic!("{d}: {text}"))
    };
    let m = &by("EndoscopeToRobot")["matrix"];
    assert_eq!(m[0], serde_json::json!([0.0, -1.0, 0.0, 100.0]));
    assert_eq!(m[2][3], 5.5);
    assert!((by("EndoscopeToRobot")["timestamp"].as_f64().unwrap() - 1_700_000_123.5).abs() < 1e-6);
    assert_eq!(by("EndoscopeToRobot")["metadata"]["Robot"], "camera_arm");
    assert_eq!(by("Status")["string"], "ENGAGED");
    assert_eq!(by("Endoscope")["shape"], serde_json::json!([1, 4, 8, 3]));
    assert_eq!(by("Endoscope")["sum"], (0..96).sum::<i64>());
    println!(
        "igtl_to_pyigtl devices={} sent={}",
        seen.len(),
        c.stats().sent
    );
}

/// A server and a raw client writing `bytes`; what the server's
/// connection then says for each of its next receives.
fn attack(
    bytes: &[u8],
    then_valid: bool,
) -> (Vec<Result<Option<Message>, Error>>, trocar_igtl::Stats) {
    let server = trocar_igtl::Server::bind("127.0.0.1:0", Limits::default()).unwrap();
    let addr = server.local_addr().unwrap();
    let payload = bytes.to_vec();
    let writer = std::thread::spawn(move || {
        let mut s = TcpStream::connect(addr).unwrap();
        s.write_all(&payload).unwrap();
        if then_valid {
            let ok = Message::new(
                "Good",
                1.0,
                Content::Text {
                    encoding: 3,
                    text: "after".into(),
                },
            );
            s.write_all(&ok.encode().unwrap()).unwrap();
        }
        std::thread::sleep(Duration::from_millis(300));
    });
    let mut c = server.accept().unwrap();
    let mut out = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline && out.len() < 3 {
        match c.receive() {
            Ok(None) => {}
            r => {
                let stop = matches!(r, Err(Error::Protocol(_) | Error::Closed(_)));
                out.push(r);
                if stop {
                    break;
                }
            }
        }
    }
    writer.join().unwrap();
    (out, c.stats().clone())
}

fn transform_bytes() -> Vec<u8> {
    Message::new(
        "Tool",
        2.0,
        Content::Transform([
            [1.0, 0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0, 2.0],
            [0.0, 0.0, 1.0, 3.0],
        ]),
    )
    .encode()
    .unwrap()
}

#[test]
fn malformed_messages_are_refused_counted_and_survived() {
    // A corrupted body: the CRC does not match; refused, and the next
    // message on the stream is received.
    let mut corrupt = transform_bytes();
    let last = corrupt.len() - 1;
    corrupt[last] ^= 0x40;
    let (r, stats) = attack(&corrupt, true);
    assert!(
        matches!(&r[0], Err(Error::Refused(m)) if m.contains("CRC-64")),
        "{r:?}"
    );
    assert!(matches!(&r[1], Ok(Some(m)) if m.device == "Good"), "{r:?}");
    assert_eq!((stats.refused, stats.received), (1, 1));
    // A header announcing 100 MB: refused before any of it is read.
    let mut huge = transform_bytes();
    huge[42..50].copy_from_slice(&100_000_000u64.to_be_bytes());
    let t0 = Instant::now();
    let (r, stats) = attack(&huge[..58], false);
    assert!(
        matches!(&r[0], Err(Error::Protocol(m)) if m.contains("100000000 bytes")),
        "{r:?}"
    );
    assert!(t0.elapsed() < Duration::from_secs(3));
    assert_eq!(stats.refused, 1);
    // A truncated header, then the peer leaves: closed, nothing decoded.
    let (r, stats) = attack(&transform_bytes()[..30], false);
    assert!(matches!(&r[0], Err(Error::Closed(_))), "{r:?}");
    assert_eq!(stats.received, 0);
    // An unknown header version.
    let mut v9 = transform_bytes();
    v9[0..2].copy_from_slice(&9u16.to_be_bytes());
    let (r, _) = attack(&v9, false);
    assert!(
        matches!(&r[0], Err(Error::Protocol(m)) if m.contains("version 9")),
        "{r:?}"
    );
    // A TRANSFORM of 40 bytes with a correct CRC: refused, stream goes on.
    let body = vec![0u8; 40];
    let h = Header {
        version: 1,
        type_name: "TRANSFORM".into(),
        device: "Short".into(),
        timestamp: (0, 0),
        body_size: 40,
        crc: trocar_igtl::header::CRC64.checksum(&body),
    };
    let mut short = h.encode().unwrap().to_vec();
    short.extend_from_slice(&body);
    let (r, stats) = attack(&short, true);
    assert!(
        matches!(&r[0], Err(Error::Refused(m)) if m.contains("48")),
        "{r:?}"
    );
    assert!(matches!(&r[1], Ok(Some(_))), "{r:?}");
    println!(
        "igtl_attacks refused_each_once stream_survived={}",
        stats.received
    );
    // A v2 body whose metadata sizes point past its end.
    let mut m = Message::new(
        "Meta",
        0.0,
        Content::Text {
            encoding: 3,
            text: "x".into(),
        },
    );
    m.version = 2;
    m.metadata = vec![("k".into(), 3, b"v".to_vec())];
    let mut b = m.encode().unwrap();
    b[58 + 4..58 + 8].copy_from_slice(&1_000_000u32.to_be_bytes());
    let crc = trocar_igtl::header::CRC64.checksum(&b[58..]);
    b[50..58].copy_from_slice(&crc.to_be_bytes());
    let (r, _) = attack(&b, true);
    assert!(matches!(&r[0], Err(Error::Refused(_))), "{r:?}");
    assert!(matches!(&r[1], Ok(Some(_))), "{r:?}");
}

#[test]
fn a_round_trip_keeps_every_field_and_an_overlong_name_is_an_error() {
    let mut m = Message::new(
        "Probe",
        12.75,
        Content::Status {
            code: 1,
            subcode: -7,
            error_name: "none".into(),
            message: "tracking".into(),
        },
    );
    m.version = 2;
    m.message_id = 42;
    m.metadata = vec![("a".into(), 106, "ü".as_bytes().to_vec())];
    let bytes = m.encode().unwrap();
    let mut h = [0u8; 58];
    h.copy_from_slice(&bytes[..58]);
    let back = Message::decode(&Header::decode(&h).unwrap(), &bytes[58..]).unwrap();
    assert_eq!(
        back,
        Message {
            other_type: "STATUS".into(),
            ..m
        }
    );
    let e = Message::new(
        "a device name over twenty bytes",
        0.0,
        Content::Text {
            encoding: 3,
            text: String::new(),
        },
    )
    .encode()
    .unwrap_err();
    assert!(e.to_string().contains("at most 20"), "{e}");
}

// ------------------------------------------------------------ registration

fn trocar_cli() -> std::path::PathBuf {
    trocar_integration_tests::plugins::built_plugins_dir().join("trocar")
}

/// Synthetic pivoting through `truth` (mm): 200 shaft poses, tracker noise
/// 0.1 mm and 0.03°, every tenth displaced 5–20 mm (an outlier).
fn pivoting_csv(truth: [f64; 3], path: &std::path::Path) {
    use nalgebra::{Rotation3, UnitQuaternion, Vector3};
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let mut g = move || -> f64 {
        // Box–Muller.
        let (a, b): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let mut text = String::from("t,x_mm,y_mm,z_mm,qw,qx,qy,qz\n");
    for k in 0..200 {
        let (a, b) = (0.4 * (g() * 0.5).tanh(), 0.4 * (g() * 0.5).tanh());
        let r = Rotation3::from_euler_angles(a + 0.0005 * g(), b + 0.0005 * g(), 0.1 * g());
        // The tool origin 60–160 mm outside the point, on the shaft (z).
        let s = 60.0 + 100.0 * (0.5 + 0.5 * (g() * 0.5).tanh());
        let mut p = Vector3::from(truth) - r * Vector3::z() * s + Vector3::new(g(), g(), g()) * 0.1;
        if k % 10 == 4 {
            p +=
                Vector3::new(g(), g(), g()).normalize() * (5.0 + 15.0 * (0.5 + 0.5 * (g()).tanh()));
        }
        let q = UnitQuaternion::from_rotation_matrix(&r);
        text.push_str(&format!(
            "{k},{},{},{},{},{},{},{}\n",
            p.x, p.y, p.z, q.w, q.i, q.j, q.k
        ));
    }
    std::fs::write(path, text).unwrap();
}

use rand::{Rng, SeedableRng};

#[test]
fn register_trocar_finds_the_point_from_a_csv_and_live_from_pyigtl() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-register");
    let truth = [212.0, -35.5, 1450.25];
    let csv = dir.join("pivoting.csv");
    pivoting_csv(truth, &csv);
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--json", "--poses"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p: Vec<f64> = v["point_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let err_mm = ((p[0] * 1e3 - truth[0]).powi(2)
        + (p[1] * 1e3 - truth[1]).powi(2)
        + (p[2] * 1e3 - truth[2]).powi(2))
    .sqrt();
    println!(
        "register_trocar csv error_mm={err_mm:.4} rms_mm={:.4} rejected={} verdict={}",
        v["rms_mm"], v["rejected"], v["verdict"]
    );
    assert!(err_mm < 0.3, "{err_mm} mm");
    assert_eq!(v["samples"], 200);
    assert!(v["rejected"].as_u64().unwrap() >= 18, "{v}");
    assert_eq!(v["verdict"], "ok");
    // The same poses live: pyigtl serves them as TRANSFORMs of "Stylus".
    let port = free_port();
    let mut child = peer(&["pivot", &port.to_string(), csv.to_str().unwrap()]);
    let o = Command::new(trocar_cli())
        .args([
            "register",
            "trocar",
            "--json",
            "--samples",
            "200",
            "--device",
            "Stylus",
            "--timeout",
            "30",
            "--igtl",
        ])
        .arg(format!("127.0.0.1:{port}"))
        .output()
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let live: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let q: Vec<f64> = live["point_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    // float32 on the wire: within a few µm of the CSV's answer.
    let d = p
        .iter()
        .zip(&q)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "register_trocar igtl samples={} differs_from_csv_m={d:e}",
        live["samples"]
    );
    assert!(d < 2e-5, "{d}");
    // Bad input says what to do.
    std::fs::write(
        dir.join("few.csv"),
        "x_mm,y_mm,z_mm,qw,qx,qy,qz\n1,2,3,1,0,0,0\n",
    )
    .unwrap();
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--poses"])
        .arg(dir.join("few.csv"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("at least 10"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::write(dir.join("cols.csv"), "x,y,z\n1,2,3\n").unwrap();
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--poses"])
        .arg(dir.join("cols.csv"))
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no column x_mm"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn register_robot_finds_the_tracker_to_base_transform() {
    use nalgebra::{Rotation3, Vector3};
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-register-robot");
    let r = Rotation3::from_euler_angles(0.2, 0.9, -2.4);
    let t = Vector3::new(0.85, -0.4, 0.3); // m
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let mut text =
        String::from("tracker_x_mm,tracker_y_mm,tracker_z_mm,robot_x_m,robot_y_m,robot_z_m\n");
    let mut robot_points = Vec::new();
    for k in 0..40 {
        let b = Vector3::new(
            rng.random_range(0.3..0.7),
            rng.random_range(-0.3..0.3),
            rng.random_range(0.2..0.7),
        );
        let mut a = r.inverse() * (b - t) * 1000.0;
        a += Vector3::new(
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
        );
        if k % 10 == 1 {
            a += Vector3::new(9.0, -7.0, 5.0);
        }
        text.push_str(&format!(
            "{},{},{},{},{},{}\n",
            a.x, a.y, a.z, b.x, b.y, b.z
        ));
        robot_points.push(b);
    }
    let csv = dir.join("pairs.csv");
    std::fs::write(&csv, text).unwrap();
    let o = Command::new(trocar_cli())
        .args(["register", "robot", "--json", "--pairs"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let m: Vec<f64> = v["transform"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(m.len(), 16);
    let worst = robot_points
        .iter()
        .map(|b| {
            let a = r.inverse() * (b - t);
            let y = Vector3::new(
                m[0] * a.x + m[1] * a.y + m[2] * a.z + m[3],
                m[4] * a.x + m[5] * a.y + m[6] * a.z + m[7],
                m[8] * a.x + m[9] * a.y + m[10] * a.z + m[11],
            );
            (y - b).norm() * 1000.0
        })
        .fold(0.0, f64::max);
    println!(
        "register_robot max_error_mm={worst:.4} rms_mm={} rejected={}",
        v["rms_mm"], v["rejected"]
    );
    assert!(worst < 0.5, "{worst}");
    assert_eq!(v["rejected"], 4);
    // And the trocar point in the robot's frame through it.
    let tf = dir.join("tf.json");
    std::fs::write(&tf, &o.stdout).unwrap();
    let truth_robot = Vector3::new(0.5, 0.05, 0.45);
    let truth_tracker = r.inverse() * (truth_robot - t) * 1000.0;
    let poses = dir.join("pivoting.csv");
    pivoting_csv([truth_tracker.x, truth_tracker.y, truth_tracker.z], &poses);
    let o = Command::new(trocar_cli())
        .args(["register", "trocar", "--json", "--poses"])
        .arg(&poses)
        .arg("--to-robot")
        .arg(&tf)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["frame"], "robot base");
    let p: Vec<f64> = v["point_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let e = (Vector3::new(p[0], p[1], p[2]) - truth_robot).norm() * 1000.0;
    println!("register_trocar_in_robot_frame error_mm={e:.4}");
    assert!(e < 0.6, "{e}");
}

// ------------------------------------------------------------ in a workspace

/// The main workspace with `extra` instances and bindings appended.
fn workspace_with(dir: &std::path::Path, name: &str, extra: &str) -> std::path::PathBuf {
    let src = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera.toml")).unwrap();
    let robots = repo_root().join("workspaces/robots");
    let text = format!(
        "{}\n{extra}",
        src.replace("\"robots/", &format!("\"{}/", robots.display()))
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn run_dir(runs: &std::path::Path) -> std::path::PathBuf {
    std::fs::read_dir(runs)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path()
}

#[test]
fn input_igtl_publishes_a_trackers_pose_in_a_running_workspace() {
    let dir = trocar_integration_tests::plugins::temp_dir("igtl-input");
    let port = free_port();
    let mut child = peer(&["server", &port.to_string()]);
    let ws = workspace_with(
        &dir,
        "input",
        &format!(
            r#"
[[instances]]
name = "stylus"
plugin = "input-igtl"
[instances.config]
connect = "127.0.0.1:{port}"
device = "StylusToTracker"

[[bindings]]
from = "stylus/pose"
to = "logger/in7"

[[bindings]]
from = "stylus/status"
to = "logger/in8"
"#
        ),
    );
    let runs = dir.join("runs");
    let o = Command::new(trocar_cli())
        .args([
            "run",
            "--quiet",
            "--realtime",
            "--duration",
            "4",
            "--runs-dir",
        ])
        .arg(&runs)
        .arg(&ws)
        .output()
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rd = run_dir(&runs);
    let pose = std::fs::read_to_string(rd.join("stylus.pose.csv")).unwrap_or_else(|e| {
        panic!(
            "{e}: {:?}",
            std::fs::read_dir(&rd)
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect::<Vec<_>>()
        )
    });
    let mut lines = pose.lines();
    let header = lines.next().unwrap();
    let last: Vec<f64> = lines
        .last()
        .expect("a pose row")
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    // vec8 → translation: t = 2 D P*.
    let cols: Vec<&str> = header.split(',').collect();
    let v: Vec<f64> = (0..8).map(|i| last[cols.len() - 8 + i]).collect();
    let p = trocar_dq::Quaternion::new(v[0], v[1], v[2], v[3]);
    let d = trocar_dq::Quaternion::new(v[4], v[5], v[6], v[7]);
    let t = (d * p.conjugate()) * 2.0;
    let t = t.to_array();
    println!("input_igtl header={header} translation_m={:?}", &t[1..]);
    for (a, b) in t[1..].iter().zip([0.0125, -0.04025, 0.3]) {
        assert!((a - b).abs() < 1e-6, "{t:?}");
    }
    let status = std::fs::read_to_string(rd.join("stylus.status.csv")).unwrap();
    let h: Vec<&str> = status.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = status.lines().last().unwrap().split(',').collect();
    let at = |n: &str| {
        row[h.iter().position(|c| c.contains(n)).unwrap()]
            .parse::<f64>()
            .unwrap()
    };
    println!(
        "input_igtl received={} refused={} stale={}",
        at("received"),
        at("refused"),
        at("stale")
    );
    assert!(at("received") >= 4.0);
    assert_eq!(at("refused"), 0.0);
    assert_eq!(at("connected"), 1.0);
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
    let o = Command::new(trocar_cli())
        .args([
            "run",
            "--quiet",
            "--realtime",
            "--duration",
            "4",
            "--runs-dir",
        ])
        .arg(dir.join("runs"))
        .arg(&ws)
        .output()
        .unwrap();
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
    // The first pose is the arm at its initial joints: the kinematics' FKM.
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
    let want: Vec<f64> = kin["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() * 1000.0)
        .collect();
    let m = &got[0]["matrix"];
    let have: Vec<f64> = (0..3).map(|i| m[i][3].as_f64().unwrap()).collect();
    let err = have
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "sink_igtl messages={} first_translation_mm={have:?} fkm_mm={want:?} max_diff_mm={err:e}",
        got.len()
    );
    assert!(err < 1e-3, "{have:?} vs {want:?}");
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
    let ws = workspace_with(
        &dir,
        "attack",
        &format!(
            r#"
[[instances]]
name = "stylus"
plugin = "input-igtl"
[instances.config]
connect = "127.0.0.1:{port}"
device = "Tool"

[[bindings]]
from = "stylus/pose"
to = "logger/in7"

[[bindings]]
from = "stylus/status"
to = "logger/in8"
"#
        ),
    );
    let runs = dir.join("runs");
    let o = Command::new(trocar_cli())
        .args([
            "run",
            "--quiet",
            "--realtime",
            "--duration",
            "4",
            "--runs-dir",
        ])
        .arg(&runs)
        .arg(&ws)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let connections = server.join().unwrap();
    let rd = run_dir(&runs);
    let pose = std::fs::read_to_string(rd.join("stylus.pose.csv")).unwrap();
    // Every pose published is the valid one (x = 100 mm): neither the
    // corrupted 999 nor the other device's 555.
    let rows: Vec<Vec<f64>> = pose
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(!rows.is_empty());
    for r in &rows {
        let (p, d) = (
            trocar_dq::Quaternion::new(r[1], r[2], r[3], r[4]),
            trocar_dq::Quaternion::new(r[5], r[6], r[7], r[8]),
        );
        let t = ((d * p.conjugate()) * 2.0).to_array();
        assert!((t[1] - 0.1).abs() < 1e-9, "{t:?}");
    }
    let status = std::fs::read_to_string(rd.join("stylus.status.csv")).unwrap();
    let h: Vec<&str> = status.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = status.lines().last().unwrap().split(',').collect();
    let at = |n: &str| {
        row[h.iter().position(|c| c.contains(n)).unwrap()]
            .parse::<f64>()
            .unwrap()
    };
    println!(
        "input_igtl_attack connections={connections} poses={} received={} refused={}",
        rows.len(),
        at("received"),
        at("refused")
    );
    assert!(
        at("refused") >= 2.0,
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
    let t0: Vec<f64> = kin["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let csv = dir.join("pivoting.csv");
    pivoting_csv([t0[0] * 1e3, t0[1] * 1e3, t0[2] * 1e3], &csv);
    // Tracker = robot base here (an identity registration).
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
        .arg(&ws)
        .args(["--robot", "camera_arm"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let p: Vec<f64> = v["point_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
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
        !o.status.success() && text.contains("from the endoscope at its initial joints"),
        "{text}"
    );
}
