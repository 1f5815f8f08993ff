//! The C header and the Rust ABI agree: every constant, size and offset.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::mem::{offset_of, size_of};
use std::path::PathBuf;
use std::process::Command;

use trocar_plugin_api::raw::*;

#[test]
fn c_header_matches_rust_layout() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("trocar-header-{}", std::process::id()));
    let src = out.with_extension("c");
    std::fs::write(
        &src,
        r#"#include <stdio.h>
#include <stddef.h>
#include "trocar_plugin.h"
#define P(x) printf(#x " %lld\n", (long long)(x))
int main(void) {
  P(TROCAR_ABI_MAJOR); P(TROCAR_ABI_MINOR);
  P(TROCAR_PORT_INPUT); P(TROCAR_PORT_OUTPUT); P(TROCAR_PORT_FEEDBACK); P(TROCAR_LOG_FAULT);
  P(TROCAR_KIND_INPUT); P(TROCAR_KIND_CONTROLLER); P(TROCAR_KIND_DRIVER); P(TROCAR_KIND_SINK);
  P(TROCAR_READ_NEW); P(TROCAR_READ_SAME); P(TROCAR_READ_NONE); P(TROCAR_ERR_BAD_PORT); P(TROCAR_ERR_BAD_MESSAGE);
  P(TROCAR_STEP_OK); P(TROCAR_STEP_FAULT); P(TROCAR_STEP_PANIC);
  P(TROCAR_LOG_ERROR); P(TROCAR_LOG_DEBUG);
  P(TROCAR_MSG_ANY); P(TROCAR_MSG_JOINT_STATE); P(TROCAR_MSG_JOINT_COMMAND); P(TROCAR_MSG_POSE);
  P(TROCAR_MSG_CAMERA_COMMAND); P(TROCAR_MSG_EVENT); P(TROCAR_MSG_METRICS); P(TROCAR_MSG_SAFETY_COMMAND); P(TROCAR_MSG_TOOL_COMMAND);
  P(TROCAR_MSG_GRIPPER_COMMAND); P(TROCAR_MSG_GRIPPER_STATE); P(TROCAR_MSG_LOG);
  P(sizeof(TrocarPortDesc)); P(offsetof(TrocarPortDesc, direction)); P(offsetof(TrocarPortDesc, msg_type));
  P(sizeof(TrocarHostApi)); P(offsetof(TrocarHostApi, read)); P(offsetof(TrocarHostApi, write));
  P(offsetof(TrocarHostApi, log)); P(offsetof(TrocarHostApi, now_ns));
  P(sizeof(TrocarPluginDescriptor)); P(offsetof(TrocarPluginDescriptor, abi_minor));
  P(offsetof(TrocarPluginDescriptor, descriptor_size)); P(offsetof(TrocarPluginDescriptor, name));
  P(offsetof(TrocarPluginDescriptor, version)); P(offsetof(TrocarPluginDescriptor, kind));
  P(offsetof(TrocarPluginDescriptor, ports)); P(offsetof(TrocarPluginDescriptor, port_count));
  P(offsetof(TrocarPluginDescriptor, create)); P(offsetof(TrocarPluginDescriptor, step));
  P(offsetof(TrocarPluginDescriptor, destroy)); P(offsetof(TrocarPluginDescriptor, config));
  P(offsetof(TrocarPluginDescriptor, config_count)); P(offsetof(TrocarPluginDescriptor, config_flags));
  P(sizeof(TrocarConfigKey)); P(offsetof(TrocarConfigKey, value_type)); P(offsetof(TrocarConfigKey, flags));
  P(offsetof(TrocarConfigKey, default_value)); P(offsetof(TrocarConfigKey, unit)); P(offsetof(TrocarConfigKey, doc));
  P(TROCAR_CONFIG_FLOAT); P(TROCAR_CONFIG_INT); P(TROCAR_CONFIG_BOOL); P(TROCAR_CONFIG_STRING); P(TROCAR_CONFIG_PATH);
  P(TROCAR_CONFIG_FLOATS); P(TROCAR_CONFIG_STRINGS); P(TROCAR_CONFIG_TABLE); P(TROCAR_CONFIG_ANY);
  P(TROCAR_CONFIG_REQUIRED); P(TROCAR_CONFIG_DECLARED);
  return 0;
}
"#,
    )
    .unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(&cc)
        .arg("-std=c99")
        .arg("-Wall")
        .arg("-Werror")
        .arg("-I")
        .arg(dir.join("include"))
        .arg(&src)
        .arg("-o")
        .arg(&out)
        .status()
        .expect("a C compiler (cc) is installed");
    assert!(status.success(), "the header compiles");
    let printed = String::from_utf8(Command::new(&out).output().unwrap().stdout).unwrap();
    let get = |k: &str| -> i64 {
        printed
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{k} ")))
            .unwrap_or_else(|| panic!("{k} not printed"))
            .parse()
            .unwrap()
    };
    let expect: &[(&str, i64)] = &[
        ("TROCAR_ABI_MAJOR", i64::from(ABI_MAJOR)),
        ("TROCAR_ABI_MINOR", i64::from(ABI_MINOR)),
        ("TROCAR_PORT_INPUT", i64::from(PORT_INPUT)),
        ("TROCAR_PORT_OUTPUT", i64::from(PORT_OUTPUT)),
        ("TROCAR_PORT_FEEDBACK", i64::from(PORT_FEEDBACK)),
        ("TROCAR_LOG_FAULT", i64::from(LOG_FAULT)),
        ("TROCAR_KIND_INPUT", i64::from(KIND_INPUT)),
        ("TROCAR_KIND_CONTROLLER", i64::from(KIND_CONTROLLER)),
        ("TROCAR_KIND_DRIVER", i64::from(KIND_DRIVER)),
        ("TROCAR_KIND_SINK", i64::from(KIND_SINK)),
        ("TROCAR_READ_NEW", i64::from(READ_NEW)),
        ("TROCAR_READ_SAME", i64::from(READ_SAME)),
        ("TROCAR_READ_NONE", i64::from(READ_NONE)),
        ("TROCAR_ERR_BAD_PORT", i64::from(ERR_BAD_PORT)),
        ("TROCAR_ERR_BAD_MESSAGE", i64::from(ERR_BAD_MESSAGE)),
        ("TROCAR_STEP_OK", i64::from(STEP_OK)),
        ("TROCAR_STEP_FAULT", i64::from(STEP_FAULT)),
        ("TROCAR_STEP_PANIC", i64::from(STEP_PANIC)),
        ("TROCAR_LOG_ERROR", i64::from(LOG_ERROR)),
        ("TROCAR_LOG_DEBUG", i64::from(LOG_DEBUG)),
        ("TROCAR_MSG_ANY", i64::from(MSG_ANY)),
        ("TROCAR_MSG_JOINT_STATE", 1),
        ("TROCAR_MSG_JOINT_COMMAND", 2),
        ("TROCAR_MSG_POSE", 3),
        ("TROCAR_MSG_CAMERA_COMMAND", 4),
        ("TROCAR_MSG_EVENT", 5),
        ("TROCAR_MSG_METRICS", 6),
        ("TROCAR_MSG_SAFETY_COMMAND", 7),
        ("TROCAR_MSG_TOOL_COMMAND", 8),
        ("TROCAR_MSG_GRIPPER_COMMAND", 9),
        ("TROCAR_MSG_GRIPPER_STATE", 10),
        ("TROCAR_MSG_LOG", 11),
        ("sizeof(TrocarPortDesc)", size_of::<PortDesc>() as i64),
        (
            "offsetof(TrocarPortDesc, direction)",
            offset_of!(PortDesc, direction) as i64,
        ),
        (
            "offsetof(TrocarPortDesc, msg_type)",
            offset_of!(PortDesc, msg_type) as i64,
        ),
        ("sizeof(TrocarHostApi)", size_of::<HostApi>() as i64),
        (
            "offsetof(TrocarHostApi, read)",
            offset_of!(HostApi, read) as i64,
        ),
        (
            "offsetof(TrocarHostApi, write)",
            offset_of!(HostApi, write) as i64,
        ),
        (
            "offsetof(TrocarHostApi, log)",
            offset_of!(HostApi, log) as i64,
        ),
        (
            "offsetof(TrocarHostApi, now_ns)",
            offset_of!(HostApi, now_ns) as i64,
        ),
        (
            "sizeof(TrocarPluginDescriptor)",
            size_of::<PluginDescriptor>() as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, abi_minor)",
            offset_of!(PluginDescriptor, abi_minor) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, descriptor_size)",
            offset_of!(PluginDescriptor, descriptor_size) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, name)",
            offset_of!(PluginDescriptor, name) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, version)",
            offset_of!(PluginDescriptor, version) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, kind)",
            offset_of!(PluginDescriptor, kind) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, ports)",
            offset_of!(PluginDescriptor, ports) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, port_count)",
            offset_of!(PluginDescriptor, port_count) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, create)",
            offset_of!(PluginDescriptor, create) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, step)",
            offset_of!(PluginDescriptor, step) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, destroy)",
            offset_of!(PluginDescriptor, destroy) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, config)",
            offset_of!(PluginDescriptor, config) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, config_count)",
            offset_of!(PluginDescriptor, config_count) as i64,
        ),
        (
            "offsetof(TrocarPluginDescriptor, config_flags)",
            offset_of!(PluginDescriptor, config_flags) as i64,
        ),
        ("sizeof(TrocarConfigKey)", size_of::<ConfigKeyDesc>() as i64),
        (
            "offsetof(TrocarConfigKey, value_type)",
            offset_of!(ConfigKeyDesc, value_type) as i64,
        ),
        (
            "offsetof(TrocarConfigKey, flags)",
            offset_of!(ConfigKeyDesc, flags) as i64,
        ),
        (
            "offsetof(TrocarConfigKey, default_value)",
            offset_of!(ConfigKeyDesc, default_value) as i64,
        ),
        (
            "offsetof(TrocarConfigKey, unit)",
            offset_of!(ConfigKeyDesc, unit) as i64,
        ),
        (
            "offsetof(TrocarConfigKey, doc)",
            offset_of!(ConfigKeyDesc, doc) as i64,
        ),
        ("TROCAR_CONFIG_FLOAT", i64::from(CONFIG_FLOAT)),
        ("TROCAR_CONFIG_INT", i64::from(CONFIG_INT)),
        ("TROCAR_CONFIG_BOOL", i64::from(CONFIG_BOOL)),
        ("TROCAR_CONFIG_STRING", i64::from(CONFIG_STRING)),
        ("TROCAR_CONFIG_PATH", i64::from(CONFIG_PATH)),
        ("TROCAR_CONFIG_FLOATS", i64::from(CONFIG_FLOATS)),
        ("TROCAR_CONFIG_STRINGS", i64::from(CONFIG_STRINGS)),
        ("TROCAR_CONFIG_TABLE", i64::from(CONFIG_TABLE)),
        ("TROCAR_CONFIG_ANY", i64::from(CONFIG_ANY)),
        ("TROCAR_CONFIG_REQUIRED", i64::from(CONFIG_REQUIRED)),
        ("TROCAR_CONFIG_DECLARED", i64::from(CONFIG_DECLARED)),
    ];
    for (k, v) in expect {
        assert_eq!(get(k), *v, "{k}: C and Rust disagree");
    }
    // The message ids of the header are trocar-msg's.
    use trocar_plugin_api::msg::{
        CameraCommandMsg, Event, GripperCommand, GripperState, JointCommand, JointState, Log,
        Message, Metrics, PoseMsg, SafetyCommand, ToolCommand,
    };
    assert_eq!(
        [
            JointState::TYPE_ID,
            JointCommand::TYPE_ID,
            PoseMsg::TYPE_ID,
            CameraCommandMsg::TYPE_ID,
            Event::TYPE_ID,
            Metrics::TYPE_ID,
            SafetyCommand::TYPE_ID,
            ToolCommand::TYPE_ID,
            GripperCommand::TYPE_ID,
            GripperState::TYPE_ID,
            Log::TYPE_ID
        ],
        [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
    );
    let _ = std::fs::remove_file(&src);
    let _ = std::fs::remove_file(&out);
}

/// The header's config readers on the text the host writes (`toml` crate,
/// as `instance_config` does): numbers, integers, booleans, strings with
/// quotes, arrays, a key that is a prefix of another, keys after tables.
#[test]
fn c_config_helpers_read_what_the_host_writes() {
    let mut t = toml::Table::new();
    t.insert("gain".into(), toml::Value::Float(-1.25e-3));
    t.insert("gain_max".into(), toml::Value::Float(7.0));
    t.insert("n".into(), toml::Value::Integer(42));
    t.insert("on".into(), toml::Value::Boolean(true));
    t.insert("name".into(), toml::Value::String("say \"hi\"\\ok".into()));
    t.insert("plain".into(), toml::Value::String("a/b.txt".into()));
    t.insert(
        "q".into(),
        toml::Value::Array(vec![1.5.into(), (-2).into(), 3e10.into()]),
    );
    let mut sub = toml::Table::new();
    sub.insert("hidden".into(), toml::Value::Float(9.0));
    t.insert("run".into(), toml::Value::Table(sub));
    let text = toml::to_string(&t).unwrap();
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("trocar-cfg-{}", std::process::id()));
    let src = out.with_extension("c");
    let lit: String = text.bytes().map(|b| format!("\\x{b:02x}")).collect();
    std::fs::write(
        &src,
        format!(
            r#"#include <stdio.h>
#include "trocar_plugin.h"
static const char T[] = "{lit}";
int main(void) {{
  const uint8_t *c = (const uint8_t *)T; size_t n = sizeof T - 1;
  double d = 0, q[4]; int64_t i = 0; int b = 0; char s[64]; size_t k = 0;
  int r;
  r = trocar_config_double(c, n, "gain", &d); printf("gain %d %.17g\n", r, d);
  r = trocar_config_double(c, n, "gain_max", &d); printf("gain_max %d %.17g\n", r, d);
  r = trocar_config_int(c, n, "n", &i); printf("n %d %lld\n", r, (long long)i);
  r = trocar_config_bool(c, n, "on", &b); printf("on %d %d\n", r, b);
  r = trocar_config_string(c, n, "name", s, sizeof s); printf("name %d [%s]\n", r, s);
  r = trocar_config_string(c, n, "plain", s, sizeof s); printf("plain %d [%s]\n", r, s);
  r = trocar_config_doubles(c, n, "q", q, 4, &k);
  printf("q %d %zu %.17g %.17g %.17g\n", r, k, q[0], q[1], q[2]);
  printf("hidden %d\n", trocar_config_double(c, n, "hidden", &d));
  printf("missing %d\n", trocar_config_double(c, n, "missing", &d));
  printf("wrong %d\n", trocar_config_double(c, n, "name", &d));
  printf("short %d\n", trocar_config_doubles(c, n, "q", q, 2, &k));
  return 0;
}}
"#
        ),
    )
    .unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Werror", "-I"])
        .arg(dir.join("include"))
        .arg(&src)
        .arg("-o")
        .arg(&out)
        .status()
        .expect("a C compiler (cc) is installed");
    assert!(status.success(), "the helpers compile");
    let printed = String::from_utf8(Command::new(&out).output().unwrap().stdout).unwrap();
    let want = [
        "gain 1 -0.00125",
        "gain_max 1 7",
        "n 1 42",
        "on 1 1",
        "name 1 [say \"hi\"\\ok]",
        "plain 1 [a/b.txt]",
        "q 1 3 1.5 -2 30000000000",
        "hidden 0",
        "missing 0",
        "wrong -1",
        "short -1",
    ];
    for w in want {
        assert!(
            printed.lines().any(|l| l == w),
            "expected `{w}` in:\n{printed}\nfrom the text:\n{text}"
        );
    }
}
