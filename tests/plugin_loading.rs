//! Conformance of the plugin ABI: the real built libraries, a plugin in C,
//! and plugins that are wrong in every way the host must survive.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use trocar_integration_tests::plugins::{
    build_c_plugin, build_c_plugin_with, built_plugins_dir, run_workspace, temp_dir,
    write_workspace,
};
use trocar_integration_tests::repo_root;
use trocar_plugin_api::raw;
use trocar_runtime::{LoadError, PluginLibrary, RunOptions, Workspace, check, discover, prepare};

/// `(port, is input, message type id)`.
type PortSpec = (&'static str, bool, u8);

const SHIPPED: [(&str, &[PortSpec]); 7] = [
    (
        "input-voice",
        &[
            ("text", true, 0),
            ("camera_command", false, 4),
            ("events", false, 5),
        ],
    ),
    (
        "controller-camera-qp",
        &[
            ("camera_command", true, 4),
            ("joint_state", true, 1),
            ("joint_command", false, 2),
            ("metrics", false, 6),
        ],
    ),
    ("input-script", &[("camera_command", false, 4)]),
    (
        "controller-camera-rcm",
        &[
            ("camera_command", true, 4),
            ("joint_state", true, 1),
            ("joint_command", false, 2),
            ("metrics", false, 6),
        ],
    ),
    (
        "driver-sim",
        &[("joint_command", true, 2), ("joint_state", false, 1)],
    ),
    (
        "sink-tracker",
        &[
            ("joint_state", true, 1),
            ("camera_command", true, 4),
            ("metrics", false, 6),
        ],
    ),
    ("sink-logger", &[("in0", true, 0)]),
];

#[test]
fn every_shipped_plugin_loads_with_its_ports() {
    let dir = built_plugins_dir();
    for (name, ports) in SHIPPED {
        let path = dir.join(trocar_runtime::plugin_file_name(name));
        let lib = PluginLibrary::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let info = lib.info();
        assert_eq!(info.name, name);
        assert_eq!(info.abi, (raw::ABI_MAJOR, raw::ABI_MINOR));
        for (pname, input, ty) in ports {
            let p = info
                .ports
                .iter()
                .find(|p| p.name == *pname)
                .unwrap_or_else(|| panic!("{name}: no port {pname}"));
            assert_eq!((p.input, p.msg_type), (*input, *ty), "{name}/{pname}");
        }
    }
    let found = discover(&[dir]);
    for (name, _) in SHIPPED {
        assert!(
            found
                .iter()
                .any(|f| f.as_ref().is_ok_and(|i| i.name == name)),
            "discover finds {name}"
        );
    }
}

#[test]
fn wrong_abi_major_is_refused_before_any_call() {
    let dir = temp_dir("wrong-abi");
    // The C plugin appends to `marker` whenever any of its functions runs.
    let marker = dir.join("called");
    let define = format!("-DMARKER=\"{}\"", marker.display());
    let src = repo_root().join("tests/plugins/c/wrong_abi.c");
    let lib = build_c_plugin_with(&src, "wrong-abi", &dir, std::slice::from_ref(&define));
    let err = PluginLibrary::load(&lib).expect_err("ABI 99 must be refused");
    match &err {
        LoadError::AbiMismatch {
            plugin_major,
            plugin_minor,
            host_major,
            ..
        } => {
            assert_eq!(
                (*plugin_major, *plugin_minor, *host_major),
                (99, 7, raw::ABI_MAJOR)
            );
        }
        other => panic!("expected an ABI mismatch, got {other}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("99.7") && text.contains(&format!("{}.{}", raw::ABI_MAJOR, raw::ABI_MINOR)),
        "{text}"
    );
    assert!(!marker.exists(), "nothing of the plugin was called");

    // The marker works: the same plugin built for the right ABI gets called.
    let ok_dir = temp_dir("right-abi");
    build_c_plugin_with(
        &src,
        "wrong-abi",
        &ok_dir,
        &[define, "-DPLUGIN_ABI_MAJOR=1".into()],
    );
    let ws = write_workspace(
        &ok_dir,
        "ws.toml",
        &format!(
            "name = \"m\"\nplugin_dirs = [\"{}\"]\n[clock]\nrate_hz = 10.0\n[[instances]]\nname = \"s\"\nplugin = \"wrong-abi\"\n",
            ok_dir.display()
        ),
    );
    let prepared = prepare(
        check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}")),
        &ok_dir.join("run"),
    )
    .unwrap();
    prepared.run(
        &RunOptions {
            duration_s: Some(0.2),
            realtime: false,
            run_dir: ok_dir.join("run"),
            stop: None,
            replay: Default::default(),
            record: false,
            profile: false,
        },
        |_| {},
    );
    let calls = std::fs::read_to_string(&marker).unwrap();
    assert_eq!(
        calls.lines().collect::<Vec<_>>(),
        ["create", "step", "step", "destroy"],
        "destroy exactly once"
    );
}

#[test]
fn a_library_without_the_entry_symbol_is_refused() {
    let dir = temp_dir("no-entry");
    let lib = build_c_plugin(
        &repo_root().join("tests/plugins/c/no_entry.c"),
        "no-entry",
        &dir,
    );
    let err = PluginLibrary::load(&lib).expect_err("no descriptor");
    assert!(matches!(err, LoadError::NoEntry { .. }), "{err}");
    assert!(err.to_string().contains("trocar_plugin_descriptor"));
    // Not a library at all.
    let junk = dir.join("libtrocar_plugin_junk.so");
    std::fs::write(&junk, b"not an ELF file").unwrap();
    assert!(matches!(
        PluginLibrary::load(&junk).unwrap_err(),
        LoadError::Open { .. }
    ));
}

fn camera_workspace(input_plugin: &str, input_config: &str, plugin_dirs: &str) -> String {
    format!(
        r#"name = "c-test"
plugin_dirs = [{plugin_dirs}]
[clock]
rate_hz = 100.0
duration_s = 1.0
[[robots]]
name = "arm"
model = "@ROBOTS@/schunk-lwa3-endoscope.toml"
initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]
[[instances]]
name = "surgeon"
plugin = "{input_plugin}"
[instances.config]
{input_config}
[[instances]]
name = "ctrl"
plugin = "controller-camera-rcm"
robot = "arm"
[[instances]]
name = "driver"
plugin = "driver-sim"
robot = "arm"
[[instances]]
name = "tracker"
plugin = "sink-tracker"
robot = "arm"
[[bindings]]
from = "surgeon/camera_command"
to = "ctrl/camera_command"
[[bindings]]
from = "driver/joint_state"
to = "ctrl/joint_state"
[[bindings]]
from = "ctrl/joint_command"
to = "driver/joint_command"
[[bindings]]
from = "driver/joint_state"
to = "tracker/joint_state"
[[bindings]]
from = "surgeon/camera_command"
to = "tracker/camera_command"
"#
    )
}

#[test]
fn the_c_example_plugin_drives_the_arm() {
    let dir = temp_dir("c-example");
    build_c_plugin(
        &repo_root().join("examples/c-plugin/c_example.c"),
        "c-example",
        &dir,
    );
    let ws = write_workspace(
        &dir,
        "ws.toml",
        &camera_workspace(
            "c-example",
            "amplitude = 0.2\nperiod_s = 2.0",
            &format!("\"{}\"", dir.display()),
        ),
    );
    let checked = check(Workspace::load(&ws).unwrap()).unwrap_or_else(|p| panic!("{p}"));
    let prepared = prepare(checked, &dir.join("run")).unwrap_or_else(|p| panic!("{p}"));
    let report = prepared.run(
        &RunOptions {
            duration_s: None,
            realtime: false,
            run_dir: dir.join("run"),
            stop: None,
            replay: Default::default(),
            record: false,
            profile: false,
        },
        |_| {},
    );
    assert!(report.faults.is_empty(), "{:?}", report.faults);
    let m = &report.metrics["trocar/c-test/tracker/metrics"];
    let get = |k: &str| m.iter().find(|(n, _)| n == k).unwrap().1;
    // The C plugin's sine moved the camera, and the RCM held.
    assert!(
        get("tip_error_max_m") > 1e-3,
        "the arm was commanded to move"
    );
    assert!(
        get("rcm_error_max_m") < 1e-3,
        "RCM kept: {}",
        get("rcm_error_max_m")
    );
    let published = report
        .published
        .iter()
        .find(|(k, _)| k == "trocar/c-test/surgeon/camera_command")
        .unwrap()
        .1;
    assert_eq!(published, 100, "one command per cycle from the C plugin");

    // Its create refuses bad configuration with its own reason.
    let bad = write_workspace(
        &dir,
        "bad.toml",
        &camera_workspace(
            "c-example",
            "period_s = -1.0",
            &format!("\"{}\"", dir.display()),
        ),
    );
    let err = prepare(
        check(Workspace::load(&bad).unwrap()).unwrap(),
        &dir.join("run2"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("need period_s > 0"), "{err}");
}

#[test]
fn a_failing_create_stops_the_run_before_anything_moves() {
    let dir = temp_dir("create-fails");
    build_c_plugin(
        &repo_root().join("tests/plugins/c/create_fails.c"),
        "create-fails",
        &dir,
    );
    let ws = write_workspace(
        &dir,
        "ws.toml",
        &camera_workspace("create-fails", "", &format!("\"{}\"", dir.display())),
    );
    let err = prepare(
        check(Workspace::load(&ws).unwrap()).unwrap(),
        &dir.join("run"),
    )
    .unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("gain must be positive (got -1)") && text.contains("surgeon"),
        "{text}"
    );
    assert!(text.contains("ws.toml:"), "names the file and line: {text}");
}

#[test]
fn a_panicking_plugin_faults_alone_and_the_robot_holds() {
    let dir = temp_dir("panic");
    let ws_text = camera_workspace("input-script", "keys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }]", "")
        .replace("plugin = \"controller-camera-rcm\"", "plugin = \"test-panic-in-step\"\n[instances.config]\npanic_at_cycle = 40")
        .replace(
            "[[instances]]\nname = \"tracker\"",
            "[[instances]]\nname = \"logger\"\nplugin = \"sink-logger\"\n[[instances]]\nname = \"tracker\"",
        )
        + "[[bindings]]\nfrom = \"driver/joint_state\"\nto = \"logger/in0\"\n";
    let ws = write_workspace(&dir, "ws.toml", &ws_text);
    let run = dir.join("run");
    let report = run_workspace(&ws, &run, None);
    assert_eq!(report.faults.len(), 1, "{:?}", report.faults);
    let f = &report.faults[0];
    assert_eq!(f.instance, "ctrl");
    assert!(
        f.reason.contains("panicked") && f.reason.contains("deliberate panic at cycle 40"),
        "{}",
        f.reason
    );
    assert!((f.time_s - 0.39).abs() < 1e-9, "{}", f.time_s);
    // The logger kept logging every cycle, and the robot stopped creeping.
    let csv = std::fs::read_to_string(run.join("driver.joint_state.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 100, "complete log: one row per cycle");
    let q1: Vec<f64> = rows.iter().map(|r| r[1]).collect();
    assert!(q1[38] > q1[2], "it crept while the controller lived");
    assert!(
        q1[40..].iter().all(|v| *v == q1[40]),
        "and holds after the fault"
    );
    assert!(
        std::fs::read_to_string(run.join("events.csv"))
            .unwrap()
            .contains("ctrl,fault")
    );
}

#[test]
fn a_plugin_built_for_abi_1_1_loads_unchanged_and_its_keys_pass_through() {
    let dir = temp_dir("abi-1-1");
    let src = repo_root().join("tests/plugins/c/abi_1_1.c");
    for (sub, extra) in [
        ("plain", vec![]),
        ("lying", vec!["-DLYING_MINOR".to_string()]),
    ] {
        let d = dir.join(sub);
        std::fs::create_dir_all(&d).unwrap();
        let lib =
            trocar_integration_tests::plugins::build_c_plugin_with(&src, "abi-one-one", &d, &extra);
        let loaded = PluginLibrary::load(&lib).unwrap_or_else(|e| panic!("{sub}: {e}"));
        assert_eq!(loaded.info().abi, (1, 1), "{sub}");
        assert!(
            loaded.info().config.is_none(),
            "{sub}: a 1.1 descriptor has no config table, whatever follows it"
        );
        // The harness (the host's side of the ABI) passes its undeclared key on.
        let mut h = trocar_plugin_api::testing::Setup::load(&lib)
            .unwrap()
            .config("any_key_at_all = 0.05")
            .create()
            .unwrap_or_else(|e| panic!("{sub}: {e}"));
        h.step().unwrap();
        let bytes = h.output_bytes(0).expect("a camera command");
        let m = <trocar_msg::CameraCommandMsg as trocar_msg::Message>::decode(bytes).unwrap();
        assert!((m.u_beta - 0.05).abs() < 1e-12, "{sub}: {m:?}");
    }
}

#[test]
fn a_malformed_config_declaration_is_refused_at_load_with_its_reason() {
    let dir = temp_dir("bad-config");
    let src = repo_root().join("tests/plugins/c/bad_config.c");
    for (flag, reason) in [
        ("NULL_TABLE", "config is null"),
        ("BAD_TYPE", "value type 42"),
        (
            "BAD_DEFAULT",
            "the default `\"fast\"` is a string, not a float",
        ),
        ("DUP_KEY", "declared twice"),
        ("HOST_KEY", "one the host gives"),
    ] {
        let d = dir.join(flag);
        std::fs::create_dir_all(&d).unwrap();
        let lib = trocar_integration_tests::plugins::build_c_plugin_with(
            &src,
            "bad-config",
            &d,
            &[format!("-D{flag}")],
        );
        let err = PluginLibrary::load(&lib)
            .err()
            .unwrap_or_else(|| panic!("{flag}: loaded"));
        assert!(
            matches!(err, LoadError::Malformed { .. }) && err.to_string().contains(reason),
            "{flag}: {err}"
        );
    }
    // The same source with a well-formed table loads, and declares it.
    let lib = trocar_integration_tests::plugins::build_c_plugin(&src, "bad-config", &dir);
    let loaded = PluginLibrary::load(&lib).unwrap();
    let keys = loaded.info().config.as_ref().expect("declared");
    assert_eq!(keys.len(), 1);
    assert_eq!(keys[0].default.as_deref(), Some("1.0"));
}
