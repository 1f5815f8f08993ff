//! Where MuJoCo's library is: a path given, `TROCAR_MUJOCO_LIB`, or the
//! `libmujoco.so` inside the installed `mujoco` Python package (PyPI's
//! wheels ship it).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use crate::{Error, Result};

/// The environment variable naming the library file.
pub const LIBRARY_ENV: &str = "TROCAR_MUJOCO_LIB";

/// What to tell a user without the library.
#[must_use]
pub fn install_hint() -> String {
    format!(
        "install it with `pip install mujoco` (its wheel ships libmujoco.so; trocar finds it through python3), or give the file: `library = \"/path/to/libmujoco.so\"` in the instance's config, or {LIBRARY_ENV}=/path/to/libmujoco.so"
    )
}

/// The `libmujoco.so*` file in `dir`, the plain name first.
fn in_dir(dir: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libmujoco.so") || n == "libmujoco.dylib")
        })
        .collect();
    found.sort_by_key(|p| p.as_os_str().len());
    found.into_iter().next()
}

/// The `mujoco` package's directory, as `python` finds it; asked once per
/// process and interpreter (a driver created again asks no Python again).
fn python_package(python: &str) -> Option<PathBuf> {
    static ASKED: Mutex<Vec<(String, Option<PathBuf>)>> = Mutex::new(Vec::new());
    let mut asked = ASKED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((_, dir)) = asked.iter().find(|(p, _)| p == python) {
        return dir.clone();
    }
    let dir = ask_python(python);
    asked.push((python.to_string(), dir.clone()));
    dir
}

/// Asks `python` where the `mujoco` package is, without importing it
/// (`importlib.util.find_spec`).
fn ask_python(python: &str) -> Option<PathBuf> {
    let out = Command::new(python)
        .args([
            "-c",
            "import importlib.util as u; s = u.find_spec('mujoco'); print(list(s.submodule_search_locations)[0] if s and s.submodule_search_locations else '')",
        ])
        .output()
        .ok()?;
    let dir = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!dir.is_empty()).then(|| PathBuf::from(dir))
}

/// The library file: `given` (a file, or a directory holding it), else
/// [`LIBRARY_ENV`], else the installed Python package's (`python`, default
/// `python3`).
///
/// # Errors
/// [`Error::Library`] when a given file does not exist; [`Error::NotFound`]
/// naming every place looked at, with [`install_hint`].
pub fn find_library(given: Option<&Path>, python: Option<&str>) -> Result<PathBuf> {
    let env = std::env::var_os(LIBRARY_ENV).map(PathBuf::from);
    for (p, what) in [
        (given.map(Path::to_path_buf), "library"),
        (env, LIBRARY_ENV),
    ] {
        let Some(p) = p else { continue };
        if p.is_dir() {
            return in_dir(&p).ok_or_else(|| Error::Library {
                path: p.clone(),
                message: format!(
                    "{what}: no libmujoco.so in this directory; {}",
                    install_hint()
                ),
            });
        }
        if !p.is_file() {
            return Err(Error::Library {
                path: p,
                message: format!("{what}: no such file; {}", install_hint()),
            });
        }
        return Ok(p);
    }
    let python = python.unwrap_or("python3");
    match python_package(python) {
        Some(dir) => in_dir(&dir).ok_or_else(|| Error::NotFound {
            tried: format!(
                "{python}'s mujoco package at {} has no libmujoco.so",
                dir.display()
            ),
            hint: install_hint(),
        }),
        None => Err(Error::NotFound {
            tried: format!(
                "no library given, {LIBRARY_ENV} unset, and {python} has no mujoco package"
            ),
            hint: install_hint(),
        }),
    }
}
