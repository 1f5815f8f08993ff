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

/// The main workspace with `extra` instances and bindings appended.
pub(crate) fn workspace_with(dir: &std::path::Path, name: &str, extra: &str) -> std::path::PathBuf {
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

#[path = "igtl/controllers.rs"]
mod controllers;
#[path = "igtl/image.rs"]
mod image;
#[path = "igtl/register.rs"]
mod register;
#[path = "igtl/workspaces.rs"]
mod workspaces;
