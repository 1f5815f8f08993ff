//! `trocar_msg.h` agrees with `trocar-msg`: for every message type, C
//! decodes what Rust encodes (each field printed and compared), encodes it
//! again to the same bytes, and refuses a truncated or mistyped message.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command;

use trocar_plugin_api::msg::*;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn c_array(name: &str, b: &[u8]) -> String {
    let mut s = format!("static const uint8_t {name}[] = {{");
    for x in b {
        let _ = write!(s, "{x},");
    }
    s.push_str("};\n");
    s
}

#[test]
fn every_message_type_round_trips_through_c() {
    let samples: Vec<(&str, Vec<u8>)> = vec![
        (
            "joint_state",
            JointState {
                time_ns: 123_456_789_012,
                position: vec![0.5, -1.25, 3.0],
                velocity: vec![0.1, 0.2, -0.3],
            }
            .encode(),
        ),
        (
            "joint_command",
            JointCommand {
                time_ns: 7,
                mode: CommandMode::Velocity,
                values: vec![1.5, -2.5],
            }
            .encode(),
        ),
        (
            "pose",
            PoseMsg {
                time_ns: 9,
                vec8: [1.0, 0.0, 0.0, 0.0, 0.0, 0.25, -0.5, 0.125],
            }
            .encode(),
        ),
        (
            "camera_command",
            CameraCommandMsg {
                time_ns: 11,
                u_alpha: 0.0872,
                u_beta: 0.61,
                u_gamma: -0.1,
                u_z: 0.05,
                buttons: 3,
            }
            .encode(),
        ),
        (
            "event",
            Event {
                time_ns: 13,
                kind: EventKind::Fault,
                source: "camera_arm".into(),
                text: "joint 3 past its limit".into(),
            }
            .encode(),
        ),
        (
            "metrics",
            Metrics {
                time_ns: 15,
                values: vec![("rcm_error".into(), 0.001), ("sigma_min".into(), 0.25)],
            }
            .encode(),
        ),
        (
            "safety_command",
            SafetyCommand {
                time_ns: 17,
                action: SafetyAction::EStop,
                robot: "tool_left".into(),
                source: "console".into(),
            }
            .encode(),
        ),
        (
            "tool_command",
            ToolCommand {
                time_ns: 19,
                position: [0.01, -0.02, 0.03],
                roll: 0.4,
                grip: 0.75,
                buttons: 1,
            }
            .encode(),
        ),
        (
            "gripper_command",
            GripperCommand {
                time_ns: 21,
                opening: 0.6,
                speed: 2.0,
            }
            .encode(),
        ),
        (
            "gripper_state",
            GripperState {
                time_ns: 23,
                opening: 0.3,
                velocity: -0.5,
            }
            .encode(),
        ),
        (
            "log",
            Log {
                time_ns: 25,
                lines: vec![
                    LogLine {
                        seq: 4,
                        time_ns: 24,
                        level: LogLevel::Warn,
                        source: "camera_controller".into(),
                        text: "gain clipped".into(),
                    },
                    LogLine {
                        seq: 1,
                        time_ns: 25,
                        level: LogLevel::Fault,
                        source: "watchdog".into(),
                        text: "stale".into(),
                    },
                ],
            }
            .encode(),
        ),
        (
            "image",
            Image {
                time_ns: 27,
                frame: "camera_arm/camera".into(),
                encoding: ImageEncoding::Rgb8,
                width: 2,
                height: 1,
                fx: 1.5,
                fy: 1.25,
                cx: 1.0,
                cy: 0.5,
                data: vec![255, 0, 0, 0, 128, 255],
            }
            .encode(),
        ),
    ];
    let mut src = String::from(
        "#include <stdio.h>\n#include \"trocar_msg.h\"\nstatic void hex(const char *k, const uint8_t *b, size_t n) { printf(\"%s \", k); for (size_t i = 0; i < n; i++) printf(\"%02x\", b[i]); printf(\"\\n\"); }\n",
    );
    for (name, bytes) in &samples {
        src.push_str(&c_array(name, bytes));
    }
    src.push_str(
        r#"int main(void) {
  uint8_t o[1024]; size_t n; uint64_t t; double a[8], v[8], x, y; uint32_t k, btn; uint8_t m; char s1[64], s2[64], names[4][32];
  if (trocar_decode_joint_state(joint_state, sizeof joint_state, &t, a, v, 8, &k)) return 1;
  printf("joint_state.f %llu %u %g %g %g %g %g %g\n", (unsigned long long)t, k, a[0], a[1], a[2], v[0], v[1], v[2]);
  n = trocar_encode_joint_state(o, sizeof o, t, a, v, k); hex("joint_state", o, n);
  printf("joint_state.cap %d\n", trocar_decode_joint_state(joint_state, sizeof joint_state, &t, a, v, 2, &k));
  printf("joint_state.short %d\n", trocar_decode_joint_state(joint_state, sizeof joint_state - 1, &t, a, v, 8, &k));
  printf("joint_state.type %d\n", trocar_decode_joint_state(pose, sizeof pose, &t, a, v, 8, &k));
  if (trocar_decode_joint_command(joint_command, sizeof joint_command, &t, &m, a, 8, &k)) return 2;
  printf("joint_command.f %llu %u %u %g %g\n", (unsigned long long)t, m, k, a[0], a[1]);
  n = trocar_encode_joint_command(o, sizeof o, t, m, a, k); hex("joint_command", o, n);
  if (trocar_decode_pose(pose, sizeof pose, &t, a)) return 3;
  printf("pose.f %llu %g %g %g\n", (unsigned long long)t, a[0], a[5], a[7]);
  n = trocar_encode_pose(o, sizeof o, t, a); hex("pose", o, n);
  if (trocar_decode_camera_command(camera_command, sizeof camera_command, &t, a, &btn)) return 4;
  printf("camera_command.f %llu %g %g %g %g %u\n", (unsigned long long)t, a[0], a[1], a[2], a[3], btn);
  n = trocar_encode_camera_command(o, sizeof o, t, a, btn); hex("camera_command", o, n);
  if (trocar_decode_event(event, sizeof event, &t, &m, s1, sizeof s1, s2, sizeof s2)) return 5;
  printf("event.f %llu %u [%s] [%s]\n", (unsigned long long)t, m, s1, s2);
  n = trocar_encode_event(o, sizeof o, t, m, s1, s2); hex("event", o, n);
  if (trocar_decode_metrics(metrics, sizeof metrics, &t, &names[0][0], 32, a, 4, &k)) return 6;
  printf("metrics.f %llu %u [%s] %g [%s] %g\n", (unsigned long long)t, k, names[0], a[0], names[1], a[1]);
  { const char *nm[2] = {names[0], names[1]}; n = trocar_encode_metrics(o, sizeof o, t, nm, a, k); hex("metrics", o, n); }
  if (trocar_decode_safety_command(safety_command, sizeof safety_command, &t, &m, s1, sizeof s1, s2, sizeof s2)) return 7;
  printf("safety_command.f %llu %u [%s] [%s]\n", (unsigned long long)t, m, s1, s2);
  n = trocar_encode_safety_command(o, sizeof o, t, m, s1, s2); hex("safety_command", o, n);
  if (trocar_decode_tool_command(tool_command, sizeof tool_command, &t, a, &x, &y, &btn)) return 8;
  printf("tool_command.f %llu %g %g %g %g %g %u\n", (unsigned long long)t, a[0], a[1], a[2], x, y, btn);
  n = trocar_encode_tool_command(o, sizeof o, t, a, x, y, btn); hex("tool_command", o, n);
  if (trocar_decode_gripper_command(gripper_command, sizeof gripper_command, &t, &x, &y)) return 9;
  printf("gripper_command.f %llu %g %g\n", (unsigned long long)t, x, y);
  n = trocar_encode_gripper_command(o, sizeof o, t, x, y); hex("gripper_command", o, n);
  if (trocar_decode_gripper_state(gripper_state, sizeof gripper_state, &t, &x, &y)) return 10;
  printf("gripper_state.f %llu %g %g\n", (unsigned long long)t, x, y);
  n = trocar_encode_gripper_state(o, sizeof o, t, x, y); hex("gripper_state", o, n);
  { uint64_t sq[2], tm[2]; uint8_t lv[2]; char src[2][32], txt[2][32];
    if (trocar_decode_log(log, sizeof log, &t, sq, tm, lv, &src[0][0], 32, &txt[0][0], 32, 2, &k)) return 11;
    printf("log.f %llu %u %llu %llu %u [%s] [%s] %llu %u [%s] [%s]\n", (unsigned long long)t, k, (unsigned long long)sq[0],
           (unsigned long long)tm[0], lv[0], src[0], txt[0], (unsigned long long)sq[1], lv[1], src[1], txt[1]);
    const char *sp[2] = {src[0], src[1]}, *tp[2] = {txt[0], txt[1]};
    n = trocar_encode_log(o, sizeof o, t, sq, tm, lv, sp, tp, k); hex("log", o, n);
    printf("log.cap %d\n", trocar_decode_log(log, sizeof log, &t, sq, tm, lv, &src[0][0], 32, &txt[0][0], 32, 1, &k)); }
  { char fr[32]; uint8_t enc; uint32_t w, h, nd; double kk[4]; const uint8_t *px;
    if (trocar_decode_image(image, sizeof image, &t, fr, sizeof fr, &enc, &w, &h, kk, &px, &nd)) return 12;
    printf("image.f %llu [%s] %u %ux%u %g %g %g %g %u %u %u\n", (unsigned long long)t, fr, enc, w, h, kk[0], kk[1], kk[2], kk[3], nd, px[0], px[5]);
    n = trocar_encode_image(o, sizeof o, t, fr, enc, w, h, kk, px, nd); hex("image", o, n);
    printf("image.short %d\n", trocar_decode_image(image, sizeof image - 1, &t, fr, sizeof fr, &enc, &w, &h, kk, &px, &nd)); }
  printf("too_small %zu\n", trocar_encode_gripper_state(o, 20, 1, 0.5, 0.5));
  return 0;
}
"#,
    );
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("trocar-msg-h-{}", std::process::id()));
    let file = out.with_extension("c");
    std::fs::write(&file, src).unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(dir.join("include"))
        .arg(&file)
        .arg("-o")
        .arg(&out)
        .status()
        .expect("a C compiler (cc) is installed");
    assert!(status.success(), "trocar_msg.h compiles with -Wall -Wextra");
    let run = Command::new(&out).output().unwrap();
    assert!(run.status.success(), "a decode failed: {:?}", run.status);
    let printed = String::from_utf8(run.stdout).unwrap();
    let line = |k: &str| -> String {
        printed
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{k} ")))
            .unwrap_or_else(|| panic!("{k} not printed:\n{printed}"))
            .to_string()
    };
    for (name, bytes) in &samples {
        assert_eq!(line(name), hex(bytes), "{name}: C re-encodes other bytes");
    }
    assert_eq!(
        line("joint_state.f"),
        "123456789012 3 0.5 -1.25 3 0.1 0.2 -0.3"
    );
    assert_eq!(line("joint_state.cap"), "-5");
    assert_eq!(line("joint_state.short"), "-1");
    assert_eq!(line("joint_state.type"), "-3");
    assert_eq!(line("joint_command.f"), "7 1 2 1.5 -2.5");
    assert_eq!(line("pose.f"), "9 1 0.25 0.125");
    assert_eq!(line("camera_command.f"), "11 0.0872 0.61 -0.1 0.05 3");
    assert_eq!(
        line("event.f"),
        "13 2 [camera_arm] [joint 3 past its limit]"
    );
    assert_eq!(line("metrics.f"), "15 2 [rcm_error] 0.001 [sigma_min] 0.25");
    assert_eq!(line("safety_command.f"), "17 3 [tool_left] [console]");
    assert_eq!(line("tool_command.f"), "19 0.01 -0.02 0.03 0.4 0.75 1");
    assert_eq!(line("gripper_command.f"), "21 0.6 2");
    assert_eq!(line("gripper_state.f"), "23 0.3 -0.5");
    assert_eq!(
        line("log.f"),
        "25 2 4 24 2 [camera_controller] [gain clipped] 1 0 [watchdog] [stale]"
    );
    assert_eq!(line("log.cap"), "-5");
    assert_eq!(
        line("image.f"),
        "27 [camera_arm/camera] 0 2x1 1.5 1.25 1 0.5 6 255 255"
    );
    assert_eq!(line("image.short"), "-1");
    assert_eq!(line("too_small"), "0");
}
