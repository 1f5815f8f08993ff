//! The plugin developer kit as a third party uses it: `trocar new plugin`
//! projects built, unit-tested, validated and run outside the repository;
//! every shipped plugin passes `trocar plugin validate`; a broken plugin
//! fails it with the right reasons; a config-key typo is caught by
//! `trocar check` at the key's line with a suggestion.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use trocar_integration_tests::plugins::{build_c_plugin, built_plugins_dir, temp_dir};
use trocar_integration_tests::{python, repo_root};

fn trocar() -> PathBuf {
    built_plugins_dir().join("trocar")
}

fn run(cmd: &mut Command) -> Output {
    cmd.output().expect("the command runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `trocar plugin validate LIB ARGS… --json`: the report.
fn validate(lib: &Path, args: &[&str]) -> (bool, serde_json::Value) {
    let o = run(Command::new(trocar())
        .args(["plugin", "validate"])
        .arg(lib)
        .args(["--json", "--steps", "20000"])
        .args(args));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("no JSON report ({e}):\n{}", text(&o)));
    (o.status.success(), report)
}

fn failed(report: &serde_json::Value) -> Vec<(String, String)> {
    report["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["pass"] == false)
        .map(|c| {
            (
                c["name"].as_str().unwrap().to_string(),
                c["reason"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

fn kind_config(kind: &str) -> &'static str {
    if kind == "controller" {
        "target = [0.0, 0.8, 0.0, 0.8, 0.0, 1.5, 0.0]"
    } else {
        ""
    }
}

#[test]
fn new_plugins_build_test_validate_and_run_outside_the_repository() {
    let root = temp_dir("sdk-new");
    assert!(
        !root.starts_with(repo_root()),
        "the projects must live outside the repository"
    );
    // Rust projects share one target directory (the SDK and serde build
    // once) and resolve offline with the repository's lock file: the
    // dependencies are the ones this build already fetched.
    let cargo_target = root.join("cargo-target");
    for lang in ["rust", "c"] {
        for kind in ["input", "controller", "driver", "sink"] {
            let name = format!("my-{lang}-{kind}");
            let o = run(Command::new(trocar())
                .args([
                    "new", "plugin", &name, "--kind", kind, "--lang", lang, "--dir",
                ])
                .arg(&root));
            assert!(o.status.success(), "{}", text(&o));
            let dir = root.join(&name);
            let lib_name = format!("libtrocar_plugin_{}.so", name.replace('-', "_"));
            let lib = if lang == "rust" {
                std::fs::copy(repo_root().join("Cargo.lock"), dir.join("Cargo.lock")).unwrap();
                for sub in ["test", "build"] {
                    let o = run(Command::new("cargo")
                        .args([sub, "--release", "--offline", "--quiet"])
                        .env("CARGO_TARGET_DIR", &cargo_target)
                        .current_dir(&dir));
                    assert!(o.status.success(), "{name}: cargo {sub}:\n{}", text(&o));
                    if sub == "test" {
                        let t = text(&o);
                        let passed: usize = t
                            .lines()
                            .filter_map(|l| l.strip_prefix("test result: ok. "))
                            .filter_map(|l| l.split(' ').next()?.parse::<usize>().ok())
                            .sum();
                        assert!(passed > 0, "{name}: the scaffold's unit tests ran:\n{t}");
                    }
                }
                // The workspace looks in target/release: put the library there.
                let built = cargo_target.join("release").join(&lib_name);
                let at = dir.join("target/release");
                std::fs::create_dir_all(&at).unwrap();
                std::fs::copy(&built, at.join(&lib_name)).unwrap();
                at.join(&lib_name)
            } else {
                let o = run(Command::new("make").current_dir(&dir));
                assert!(o.status.success(), "{name}: make:\n{}", text(&o));
                let o = run(Command::new("make").arg("test").current_dir(&dir));
                assert!(o.status.success(), "{name}: make test:\n{}", text(&o));
                assert!(text(&o).contains("100 steps"), "{}", text(&o));
                if kind == "controller" {
                    cmake_build(&dir);
                }
                dir.join(&lib_name)
            };
            let (ok, report) = validate(&lib, &["--config", kind_config(kind)]);
            assert!(ok, "{name}: {:?}", failed(&report));
            assert_eq!(report["passed"], 11, "{name}");
            let runs = root.join(format!("runs-{name}"));
            let o = run(Command::new(trocar())
                .arg("run")
                .arg(dir.join(format!("{name}.toml")))
                .arg("--runs-dir")
                .arg(&runs));
            let t = text(&o);
            assert!(o.status.success(), "{name}: trocar run:\n{t}");
            assert!(
                t.contains("ENGAGED at the end"),
                "{name}: the arm moved:\n{t}"
            );
            println!(
                "{name}: built, unit-tested, 11/11 checks, ran ({})",
                report["checks"][10]["figures"]
            );
        }
    }
}

/// The C project's CMakeLists.txt builds the library and runs the unit
/// test with ctest, when CMake is installed (it is not among the test
/// command's requirements: `make` is).
fn cmake_build(dir: &Path) {
    if !Command::new("cmake")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        println!("cmake not installed: the CMakeLists.txt is not built here");
        return;
    }
    let build = dir.join("build");
    let o = run(Command::new("cmake")
        .arg("-S")
        .arg(dir)
        .arg("-B")
        .arg(&build));
    assert!(o.status.success(), "cmake configure:\n{}", text(&o));
    let o = run(Command::new("cmake").arg("--build").arg(&build));
    assert!(o.status.success(), "cmake build:\n{}", text(&o));
    let o = run(Command::new("ctest")
        .arg("--output-on-failure")
        .current_dir(&build));
    assert!(o.status.success(), "ctest:\n{}", text(&o));
    assert!(
        std::fs::read_dir(&build)
            .unwrap()
            .filter_map(Result::ok)
            .any(|e| e
                .file_name()
                .to_string_lossy()
                .starts_with("libtrocar_plugin_")),
        "cmake built the plugin library"
    );
    println!("cmake: built and ctest passed in {}", build.display());
}

#[test]
fn every_shipped_plugin_passes_validate() {
    let fmus = temp_dir("sdk-fmus");
    let o = run(Command::new(python())
        .arg(repo_root().join("tests/fmus/build.py"))
        .arg(&fmus));
    assert!(o.status.success(), "test FMUs: {}", text(&o));
    let servo = fmus.join("fmi2/joint_servo.fmu");
    let lag = fmus.join("fmi2/lag.fmu");
    let ws = repo_root().join("workspaces");
    let driver_fmu = format!(
        "fmu = {:?}\nstep = 0.001\ncommands = [{}]\npositions = [{}]\ninitial = [{}]\nparameters = {{ omega = 100.0, zeta = 1.0 }}",
        servo.display().to_string(),
        (1..=7)
            .map(|i| format!("\"q_cmd_{i}\""))
            .collect::<Vec<_>>()
            .join(", "),
        (1..=7)
            .map(|i| format!("\"q_{i}\""))
            .collect::<Vec<_>>()
            .join(", "),
        (1..=7)
            .map(|i| format!("\"q0_{i}\""))
            .collect::<Vec<_>>()
            .join(", "),
    );
    let fmu = format!(
        "fmu = {:?}\nstep = 0.01\ninputs = [{{ port = \"in0\", field = \"position[0]\", variable = \"u\" }}]\nparameters = {{ T = 50.0, x0 = 0.0 }}",
        lag.display().to_string()
    );
    let plans: Vec<(&str, String, Vec<&str>)> = vec![
        ("controller-camera-rcm", String::new(), vec![]),
        ("controller-camera-qp", String::new(), vec![]),
        (
            "controller-tool-rcm",
            "camera = \"cam\"".into(),
            vec!["--other-robot", "cam"],
        ),
        ("driver-sim", String::new(), vec![]),
        ("driver-fmu", driver_fmu, vec![]),
        // MuJoCo's library from the `mujoco` package the tests install.
        ("driver-mujoco", String::new(), vec![]),
        ("fmu", fmu, vec![]),
        ("sink-tracker", String::new(), vec![]),
        ("sink-logger", String::new(), vec![]),
        ("sensor-endoscope", "width = 64\nheight = 48".into(), vec![]),
        (
            "input-script",
            "keys = [{ t = 0.0, u = [0.0, 0.1, 0.0, 0.0] }]".into(),
            vec![],
        ),
        (
            "input-voice",
            format!(
                "file = {:?}",
                ws.join("scripts/voice-demo.txt").display().to_string()
            ),
            vec![],
        ),
        (
            "input-joystick",
            format!(
                "recording = {:?}",
                ws.join("recordings/joystick-demo.js").display().to_string()
            ),
            vec![],
        ),
        // The OpenIGTLink plugins with no server there: their threads retry,
        // their steps never wait for the network.
        (
            "input-igtl",
            "connect = \"127.0.0.1:9\"\ndevice = \"Tool\"".into(),
            vec![],
        ),
        ("sink-igtl", "connect = \"127.0.0.1:9\"".into(), vec![]),
        (
            "input-omega7",
            format!(
                "sdk_path = {:?}",
                built_plugins_dir().join("libdhd.so").display().to_string()
            ),
            vec![],
        ),
    ];
    let dir = built_plugins_dir();
    for (plugin, config, extra) in &plans {
        let lib = dir.join(format!("libtrocar_plugin_{}.so", plugin.replace('-', "_")));
        let mut args = vec!["--config", config.as_str()];
        args.extend(extra.iter().copied());
        let (ok, report) = validate(&lib, &args);
        assert!(ok, "{plugin}: {:?}", failed(&report));
        println!("{plugin}: 11/11 ({})", report["checks"][10]["figures"]);
    }
    // Every shipped plugin is in the plan.
    let shipped = std::fs::read_dir(repo_root().join("plugins"))
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.path().join("src/lib.rs").is_file())
        .filter(|e| {
            std::fs::read_to_string(e.path().join("src/lib.rs"))
                .unwrap()
                .contains("export_plugin!")
        })
        .count();
    assert_eq!(
        shipped,
        plans.len(),
        "a shipped plugin is missing from the plan"
    );
}

#[test]
fn a_broken_c_plugin_fails_validate_with_its_reasons() {
    let dir = temp_dir("sdk-broken");
    let lib = build_c_plugin(
        &repo_root().join("tests/plugins/c/broken.c"),
        "broken",
        &dir,
    );
    let o = run(Command::new(trocar())
        .args(["plugin", "validate"])
        .arg(&lib)
        .args(["--steps", "2000"]));
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let (_, report) = validate(&lib, &[]);
    let f = failed(&report);
    let reason = |name: &str| {
        f.iter()
            .find(|(n, _)| n == name)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| panic!("{name} did not fail: {f:?}"))
    };
    assert!(
        reason("create-garbage").contains("create accepted"),
        "{f:?}"
    );
    assert!(
        reason("create-unknown-key").contains("accepted silently"),
        "{f:?}"
    );
    assert!(reason("step-nan").contains("SIGSEGV"), "{f:?}");
    assert!(reason("outputs-valid").contains("not finite"), "{f:?}");
    // The checks it does not break pass: the validator survived the crash.
    for ok in [
        "descriptor",
        "file-name",
        "create-empty",
        "step-no-inputs",
        "lifecycle",
    ] {
        assert!(!f.iter().any(|(n, _)| n == ok), "{ok} failed: {f:?}");
    }
}

#[test]
fn a_config_key_typo_is_caught_at_its_line_with_a_suggestion() {
    let dir = temp_dir("sdk-typo");
    let src = std::fs::read_to_string(repo_root().join("workspaces/lwa3-camera.toml")).unwrap();
    let robots = repo_root().join("workspaces/robots");
    let typo = src
        .replace("interpolation_points = 5", "interpolation_pionts = 5")
        .replace("step_tolerance = 0.001", "step_tolerance = \"small\"")
        .replace("robots/", &format!("{}/", robots.display()));
    let ws = dir.join("typo.toml");
    std::fs::write(&ws, &typo).unwrap();
    let line_of = |needle: &str| typo.lines().position(|l| l.contains(needle)).unwrap() + 1;
    let o = run(Command::new(trocar()).arg("check").arg(&ws));
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(
        t.contains(&format!(":{}:", line_of("interpolation_pionts")))
            && t.contains("did you mean `interpolation_points`?"),
        "{t}"
    );
    assert!(
        t.contains(&format!(":{}:", line_of("step_tolerance")))
            && t.contains("`step_tolerance` is a string; controller-camera-rcm takes a float here"),
        "{t}"
    );
    let o = run(Command::new(trocar()).args(["plugins", "--config", "controller-camera-rcm"]));
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.lines()
            .any(|l| l.starts_with("interpolation_points") && l.contains("int")),
        "{t}"
    );
}
