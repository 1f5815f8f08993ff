//! Finding plugin libraries: the naming convention, the search path, and
//! what a directory holds.

use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::ffi::{PluginInfo, PluginLibrary};

/// The file name a plugin named `name` is looked up by:
/// `libtrocar_plugin_<name, '-' → '_'>.so` (`.dylib` on macOS,
/// `trocar_plugin_<…>.dll` on Windows).
#[must_use]
pub fn plugin_file_name(name: &str) -> String {
    let stem = format!("trocar_plugin_{}", name.replace('-', "_"));
    if cfg!(target_os = "windows") {
        format!("{stem}.dll")
    } else if cfg!(target_os = "macos") {
        format!("lib{stem}.dylib")
    } else {
        format!("lib{stem}.so")
    }
}

/// Where plugins are looked for, in order: the workspace's `plugin_dirs`,
/// each entry of `$TROCAR_PLUGIN_PATH`, and the directory of the running
/// `trocar` binary (a cargo build puts the shipped plugins there).
#[must_use]
pub fn plugin_search_path(extra: &[PathBuf]) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = extra.to_vec();
    if let Some(p) = std::env::var_os("TROCAR_PLUGIN_PATH") {
        dirs.extend(std::env::split_paths(&p));
    }
    if let Some(d) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        dirs.push(d.clone());
        // Test binaries live in target/<profile>/deps.
        if d.file_name().is_some_and(|n| n == "deps")
            && let Some(p) = d.parent()
        {
            dirs.push(p.to_path_buf());
        }
    }
    dirs
}

/// Finds the library of plugin `name`.
#[must_use]
pub fn find_plugin(name: &str, dirs: &[PathBuf]) -> Option<PathBuf> {
    let file = plugin_file_name(name);
    dirs.iter().map(|d| d.join(&file)).find(|p| p.is_file())
}

/// The shared libraries (`.so`, `.dylib`, `.dll`) in `dir`, sorted, with
/// their file names; none when it cannot be read.
#[must_use]
pub fn shared_libraries(dir: &Path) -> Vec<(PathBuf, String)> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<(PathBuf, String)> = rd
        .filter_map(Result::ok)
        .filter_map(|e| {
            let n = e.file_name().into_string().ok()?;
            (n.ends_with(".so") || n.ends_with(".dylib") || n.ends_with(".dll"))
                .then(|| (e.path(), n))
        })
        .collect();
    files.sort();
    files
}

/// Whether a file name follows the plugin naming convention
/// (`libtrocar_plugin_*` / `trocar_plugin_*`).
#[must_use]
pub fn is_plugin_file_name(name: &str) -> bool {
    name.starts_with("libtrocar_plugin_") || name.starts_with("trocar_plugin_")
}

/// Files in `dirs` that look like a misnamed library of plugin `name`
/// (`libsink_tip_speed.so` beside the expected
/// `libtrocar_plugin_sink_tip_speed.so`): shared libraries whose name
/// contains the plugin's name with `-` or `_`.
#[must_use]
pub fn near_misses(name: &str, dirs: &[PathBuf]) -> Vec<PathBuf> {
    let expected = plugin_file_name(name);
    let a = name.replace('-', "_");
    let b = name.replace('_', "-");
    dirs.iter()
        .flat_map(|d| shared_libraries(d))
        .filter(|(_, n)| n != &expected && (n.contains(&a) || n.contains(&b)))
        .map(|(p, _)| p)
        .collect()
}

/// The error text of a plugin that is not found: the file looked for, the
/// directories, what to do, and any near-miss file seen.
#[must_use]
pub fn not_found_message(name: &str, dirs: &[PathBuf]) -> String {
    let mut m = format!(
        "plugin `{name}` not found (looked for {} in {}); build it (cargo build --release --workspace) or add its directory to plugin_dirs or TROCAR_PLUGIN_PATH",
        plugin_file_name(name),
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let near = near_misses(name, dirs);
    if !near.is_empty() {
        m.push_str(&format!(
            "; seen instead: {} (a plugin library must be named {}: for a Rust crate, name the package trocar-plugin-{name})",
            near.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            plugin_file_name(name),
        ));
    }
    m
}

/// Every plugin library found in `dirs` (by the naming convention), loaded
/// to read its descriptor, with the error of any that fails.
#[must_use]
pub fn discover(dirs: &[PathBuf]) -> Vec<Result<PluginInfo, Error>> {
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for d in dirs {
        let files = shared_libraries(d)
            .into_iter()
            .filter(|(_, n)| is_plugin_file_name(n))
            .map(|(p, _)| p);
        for f in files {
            let Some(name) = f.file_name().map(|n| n.to_os_string()) else {
                continue;
            };
            if !seen.insert(name) {
                continue;
            }
            out.push(PluginLibrary::load(&f).map(|l| l.info().clone()));
        }
    }
    out
}
