//! `trocar new plugin` and `trocar sdk path`: a plugin project that builds
//! outside this repository, with a unit test and a workspace that loads it.

use std::path::{Path, PathBuf};

use crate::error::{CliError, CliResult};

/// `trocar new …`.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum NewCommand {
    /// A plugin project (Rust or C) that builds on its own, with a unit
    /// test and a workspace file that loads it.
    Plugin(NewPluginArgs),
}

/// What the plugin is for.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum KindArg {
    /// Commands from a person or a script (here: a camera command).
    Input,
    /// Joint commands from states and commands (here: joint homing).
    Controller,
    /// A robot (here: a simulated arm with a lag).
    Driver,
    /// Consumes (here: a joint speed monitor).
    Sink,
}

impl KindArg {
    fn name(self) -> &'static str {
        match self {
            Self::Input => "input",
            Self::Controller => "controller",
            Self::Driver => "driver",
            Self::Sink => "sink",
        }
    }
}

/// The plugin's language.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Lang {
    /// A cdylib crate on trocar-plugin-api, tested with testing::Harness.
    Rust,
    /// A C99 shared library on trocar_plugin.h and trocar_msg.h (Makefile
    /// and CMakeLists.txt).
    C,
}

/// Arguments of `trocar new plugin`.
#[derive(Debug, clap::Args)]
pub(crate) struct NewPluginArgs {
    /// The plugin's name: lowercase letters, digits and `-` (e.g.
    /// `joint-homing`); the project is created in DIR/NAME.
    name: String,
    /// What the plugin is for; each kind starts from a small working example.
    #[arg(long, value_enum)]
    kind: KindArg,
    /// The language.
    #[arg(long, value_enum, default_value = "rust")]
    lang: Lang,
    /// The directory to create the project in.
    #[arg(long, value_name = "DIR", default_value = ".")]
    dir: PathBuf,
}

/// `trocar sdk …`.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum SdkCommand {
    /// Where the SDK is: the Rust crate (trocar-plugin-api) or, with --c,
    /// the directory of trocar_plugin.h and trocar_msg.h.
    Path(SdkPathArgs),
    /// The message reference (every type, field and unit) as Markdown.
    Messages,
}

/// Arguments of `trocar sdk path`.
#[derive(Debug, clap::Args)]
pub(crate) struct SdkPathArgs {
    /// The C headers' directory instead of the Rust crate's.
    #[arg(long)]
    c: bool,
}

const PLUGIN_H: &str = include_str!("../../plugin-api/include/trocar_plugin.h");
const MSG_H: &str = include_str!("../../plugin-api/include/trocar_msg.h");
const ROBOT: &str = include_str!("../../../workspaces/robots/schunk-lwa3-endoscope.toml");

/// The SDK crate's directory in the trocar checkout this binary was built
/// from, if it is still there.
fn sdk_dir() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../plugin-api");
    std::fs::canonicalize(d)
        .ok()
        .filter(|d| d.join("Cargo.toml").is_file())
}

pub(crate) fn run_sdk(cmd: &SdkCommand) -> CliResult {
    let a = match cmd {
        SdkCommand::Path(a) => a,
        SdkCommand::Messages => {
            print!("{}", crate::msgref::reference());
            return Ok(());
        }
    };
    let dir = sdk_dir().ok_or_else(|| {
        CliError(
            "the trocar checkout this binary was built from is gone: depend on trocar-plugin-api by version, and take the C headers from a project `trocar new plugin --lang c` creates (it copies them)".into(),
        )
    })?;
    println!("{}", if a.c { dir.join("include") } else { dir }.display());
    Ok(())
}

/// A plugin name as the host looks it up.
fn check_name(name: &str) -> CliResult {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && !name.ends_with('-')
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
    if ok {
        Ok(())
    } else {
        Err(CliError(format!(
            "plugin name `{name}`: use lowercase letters, digits and `-`, starting with a letter (e.g. joint-homing)"
        )))
    }
}

/// `joint-homing` → `JointHoming`.
fn type_name(name: &str) -> String {
    name.split('-')
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        })
        .collect()
}

fn fill(template: &str, vars: &[(&str, String)]) -> String {
    let mut s = template.to_string();
    for (k, v) in vars {
        s = s.replace(&format!("{{{{{k}}}}}"), v);
    }
    s
}

pub(crate) fn run_new(cmd: &NewCommand) -> CliResult {
    let NewCommand::Plugin(a) = cmd;
    check_name(&a.name)?;
    let root = a.dir.join(&a.name);
    if root.exists()
        && std::fs::read_dir(&root)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(CliError(format!(
            "{} exists and is not empty: choose another name or --dir",
            root.display()
        )));
    }
    let lib_name = a.name.replace('-', "_");
    let sdk = sdk_dir();
    let (body, build, dirs, test_config) = match (a.lang, a.kind) {
        (Lang::Rust, k) => (
            match k {
                KindArg::Input => include_str!("../templates/rust/input.rs"),
                KindArg::Controller => include_str!("../templates/rust/controller.rs"),
                KindArg::Driver => include_str!("../templates/rust/driver.rs"),
                KindArg::Sink => include_str!("../templates/rust/sink.rs"),
            },
            "cargo build --release".to_string(),
            "\"target/release\", \"target/debug\"".to_string(),
            String::new(),
        ),
        (Lang::C, k) => (
            match k {
                KindArg::Input => include_str!("../templates/c/input.c"),
                KindArg::Controller => include_str!("../templates/c/controller.c"),
                KindArg::Driver => include_str!("../templates/c/driver.c"),
                KindArg::Sink => include_str!("../templates/c/sink.c"),
            },
            "make && make test".to_string(),
            "\".\"".to_string(),
            if matches!(k, KindArg::Controller) {
                "target = [0.0, 0.8, 0.0, 0.8, 0.0, 1.5, 0.0]\\nspeed = 0.2\\n\\n".to_string()
            } else {
                String::new()
            },
        ),
    };
    let vars = [
        ("name", a.name.clone()),
        ("Type", type_name(&a.name)),
        ("lib_name", lib_name.clone()),
        ("kind", a.kind.name().to_string()),
        ("build", build),
        ("plugin_dirs", dirs),
        ("test_config", test_config),
        ("sdk_version", env!("CARGO_PKG_VERSION").to_string()),
        (
            "sdk_rust",
            sdk.as_ref()
                .map(|d| d.display().to_string().replace('\\', "/"))
                .unwrap_or_default(),
        ),
    ];
    let ws = include_str!("../templates/workspace/head.toml").to_string()
        + match a.kind {
            KindArg::Input => include_str!("../templates/workspace/input.toml"),
            KindArg::Controller => include_str!("../templates/workspace/controller.toml"),
            KindArg::Driver => include_str!("../templates/workspace/driver.toml"),
            KindArg::Sink => include_str!("../templates/workspace/sink.toml"),
        }
        + include_str!("../templates/workspace/tail.toml");
    let mut files: Vec<(PathBuf, String)> = vec![
        (PathBuf::from(format!("{}.toml", a.name)), fill(&ws, &vars)),
        (
            PathBuf::from("robots/schunk-lwa3-endoscope.toml"),
            ROBOT.to_string(),
        ),
    ];
    match a.lang {
        Lang::Rust => {
            let mut cargo = fill(include_str!("../templates/rust/Cargo.toml"), &vars);
            if sdk.is_none() {
                cargo = cargo.replace(", path = \"\"", "");
            }
            files.push((PathBuf::from("Cargo.toml"), cargo));
            files.push((PathBuf::from("src/lib.rs"), fill(body, &vars)));
            files.push((PathBuf::from(".gitignore"), "/target\n".into()));
        }
        Lang::C => {
            files.push((PathBuf::from(format!("{lib_name}.c")), fill(body, &vars)));
            files.push((
                PathBuf::from("test_plugin.c"),
                fill(include_str!("../templates/c/test_plugin.c"), &vars),
            ));
            files.push((
                PathBuf::from("Makefile"),
                fill(include_str!("../templates/c/Makefile"), &vars),
            ));
            files.push((
                PathBuf::from("CMakeLists.txt"),
                fill(include_str!("../templates/c/CMakeLists.txt"), &vars),
            ));
            files.push((PathBuf::from("include/trocar_plugin.h"), PLUGIN_H.into()));
            files.push((PathBuf::from("include/trocar_msg.h"), MSG_H.into()));
            files.push((
                PathBuf::from(".gitignore"),
                "*.so\n/test_plugin\n/build\n".into(),
            ));
        }
    }
    files.push((PathBuf::from("README.md"), readme(a, &lib_name)));
    for (rel, text) in &files {
        let path = root.join(rel);
        if let Some(p) = path.parent() {
            std::fs::create_dir_all(p)
                .map_err(|e| CliError(format!("cannot create {}: {e}", p.display())))?;
        }
        std::fs::write(&path, text)
            .map_err(|e| CliError(format!("cannot write {}: {e}", path.display())))?;
    }
    println!(
        "created {} ({} {} plugin `{}`, {} files)",
        root.display(),
        if a.lang == Lang::Rust { "Rust" } else { "C" },
        a.kind.name(),
        a.name,
        files.len()
    );
    print!("{}", next_steps(a, &lib_name));
    if a.lang == Lang::Rust && sdk.is_none() {
        println!(
            "note: this trocar binary was built from a checkout that is gone, so Cargo.toml depends on trocar-plugin-api by version only"
        );
    }
    Ok(())
}

fn next_steps(a: &NewPluginArgs, lib_name: &str) -> String {
    let lib = match a.lang {
        Lang::Rust => format!("target/release/libtrocar_plugin_{lib_name}.so"),
        Lang::C => format!("libtrocar_plugin_{lib_name}.so"),
    };
    let build = match a.lang {
        Lang::Rust => "cargo test && cargo build --release",
        Lang::C => "make && make test",
    };
    format!(
        "next:\n  cd {}\n  {build}\n  trocar plugin validate {lib}\n  trocar run {}.toml\n",
        a.dir.join(&a.name).display(),
        a.name
    )
}

fn readme(a: &NewPluginArgs, lib_name: &str) -> String {
    format!(
        "# {name}\n\nA trocar {kind} plugin, created by `trocar new plugin`.\n\n```sh\n{steps}```\n\n\
         `{name}.toml` is a workspace that loads it in a simulated room (the LWA3\n\
         endoscope arm of the thesis). The plugin declares its ports and its\n\
         configuration keys in its descriptor: `trocar plugins --config {name}`\n\
         lists them and `trocar check` refuses any other key at its line.\n\
         See trocar's docs/plugin-guide.md.\n",
        name = a.name,
        kind = a.kind.name(),
        steps = next_steps(a, lib_name)
            .lines()
            .skip(2)
            .map(|l| l.trim_start().to_string() + "\n")
            .collect::<String>(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_types() {
        assert!(check_name("joint-homing").is_ok());
        assert!(check_name("Joint").is_err());
        assert!(check_name("a_b").is_err());
        assert!(check_name("x-").is_err());
        assert!(check_name("").is_err());
        assert_eq!(type_name("joint-homing2"), "JointHoming2");
        assert_eq!(
            fill(
                "{{name}}/{{Type}}",
                &[("name", "a-b".into()), ("Type", "AB".into())]
            ),
            "a-b/AB"
        );
    }
}
