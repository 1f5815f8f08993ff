//! Where instances write: inside their run directory, and no file by two
//! writers.
//!
//! An instance's `dir` configuration key (the logger's) names where it
//! writes, relative to the run directory: an absolute path or a `..`
//! component would write outside it (over another run's log, or anywhere
//! the user may write), so `check` refuses both. Two loggers writing into
//! the same directory would write the same `run.mcap` and CSV files, one
//! over the other: `check` refuses that too, naming both.

use std::collections::BTreeMap;
use std::path::{Component, Path};

use crate::error::Problem;
use crate::workspace::Workspace;

/// The configuration key that names where an instance writes.
pub const WRITE_DIR_KEY: &str = "dir";

/// Plugins whose file names do not depend on their instance's name: two
/// of them in one directory write the same files.
const SHARED_FILE_NAMES: [&str; 1] = ["sink-logger"];

/// Adds a problem for every `dir` that leaves the run directory and for
/// every two instances that would write the same files.
pub(crate) fn check_write_paths(ws: &Workspace, problems: &mut Vec<Problem>) {
    let mut writers: BTreeMap<String, &str> = BTreeMap::new();
    for inst in &ws.instances {
        let at = inst
            .config_at
            .get(WRITE_DIR_KEY)
            .copied()
            .unwrap_or(inst.at);
        let dir = match inst.config.get(WRITE_DIR_KEY) {
            None => String::new(),
            Some(toml::Value::String(d)) => d.clone(),
            Some(v) => {
                problems.push(Problem {
                    file: ws.path.clone(),
                    at: Some(at),
                    message: format!(
                        "instance `{}`: {WRITE_DIR_KEY} = {v}: write a relative path (a string) inside the run directory",
                        inst.name
                    ),
                });
                continue;
            }
        };
        let p = Path::new(&dir);
        let leaves = p.is_absolute()
            || p.components().any(|c| {
                matches!(
                    c,
                    Component::ParentDir | Component::RootDir | Component::Prefix(_)
                )
            });
        if leaves {
            problems.push(Problem {
                file: ws.path.clone(),
                at: Some(at),
                message: format!(
                    "instance `{}`: {WRITE_DIR_KEY} = \"{dir}\" leaves the run directory: an instance writes only inside it; write a relative path without `..` (e.g. \"{}\")",
                    inst.name, inst.name
                ),
            });
            continue;
        }
        if !SHARED_FILE_NAMES.contains(&inst.plugin.as_str()) {
            continue;
        }
        // The same directory however it is spelled (`a/./b/` is `a/b`).
        let norm: Vec<String> = p
            .components()
            .filter(|c| matches!(c, Component::Normal(_)))
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        let norm = norm.join("/");
        if let Some(first) = writers.insert(norm.clone(), &inst.name) {
            problems.push(Problem {
                file: ws.path.clone(),
                at: Some(at),
                message: format!(
                    "instance `{}` would write the same files as `{first}` (both in the run directory{}): give one of them {WRITE_DIR_KEY} = \"{}\"",
                    inst.name,
                    if norm.is_empty() {
                        String::new()
                    } else {
                        format!("'s {norm}/")
                    },
                    inst.name
                ),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problems(instances: &str) -> Vec<String> {
        let text =
            format!("name = \"w\"\n[clock]\nmode = \"simulated\"\nrate_hz = 100.0\n{instances}");
        let ws = Workspace::parse(Path::new("w.toml"), &text).unwrap();
        let mut p = Vec::new();
        check_write_paths(&ws, &mut p);
        p.into_iter()
            .map(|p| format!("{}: {}", p.at.map_or(0, |a| a.line), p.message))
            .collect()
    }

    const LOGGER: &str = "[[instances]]\nname = \"NAME\"\nplugin = \"sink-logger\"\n";

    #[test]
    fn a_dir_outside_the_run_directory_is_refused_at_its_line() {
        for bad in ["../../victim-run", "/etc", "logs/../../x"] {
            let t = format!(
                "{}[instances.config]\ndir = \"{bad}\"\n",
                LOGGER.replace("NAME", "log")
            );
            let p = problems(&t);
            assert_eq!(p.len(), 1, "{bad}: {p:?}");
            assert!(p[0].starts_with("9: "), "{p:?}");
            assert!(p[0].contains("leaves the run directory"), "{p:?}");
        }
        let ok = format!(
            "{}[instances.config]\ndir = \"logs/a\"\n",
            LOGGER.replace("NAME", "log")
        );
        assert!(problems(&ok).is_empty());
    }

    #[test]
    fn two_loggers_in_one_directory_are_refused() {
        let two = format!(
            "{}{}",
            LOGGER.replace("NAME", "a"),
            LOGGER.replace("NAME", "b")
        );
        let p = problems(&two);
        assert_eq!(p.len(), 1, "{p:?}");
        assert!(
            p[0].contains("`b` would write the same files as `a`"),
            "{p:?}"
        );
        let spelled = format!(
            "{}[instances.config]\ndir = \"x/\"\n{}[instances.config]\ndir = \"./x\"\n",
            LOGGER.replace("NAME", "a"),
            LOGGER.replace("NAME", "b")
        );
        assert_eq!(problems(&spelled).len(), 1);
        let apart = format!(
            "{}{}[instances.config]\ndir = \"b\"\n",
            LOGGER.replace("NAME", "a"),
            LOGGER.replace("NAME", "b")
        );
        assert!(problems(&apart).is_empty());
        // Trackers name their files after their instance: no clash.
        let trackers = "[[instances]]\nname = \"t1\"\nplugin = \"sink-tracker\"\n[[instances]]\nname = \"t2\"\nplugin = \"sink-tracker\"\n";
        assert!(problems(trackers).is_empty());
    }
}
