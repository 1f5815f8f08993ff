//! `trocar report RUN.mcap -o DIR`: PNG plots of a logged run — RCM error,
//! tip tracking error, joint positions and velocities, the tip path — with
//! the same plotting code as the experiments, a contact sheet of every
//! logged camera (`frames-<instance>.<port>.png`) and a picture of the 3D
//! view (`room.png`: the log's `/scene` placed by its `/tf`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::plot::{Panel, Series, write_panels};
use crate::{Result as ExpResult, ensure_dir};

/// Why a file cannot be reported on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not an MCAP file, or damaged.
    #[error("{}: not a readable MCAP file ({message}); a run killed with SIGKILL can be recovered with `mcap recover`", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// The reader's message.
        message: String,
    },
    /// An MCAP that trocar did not write, or of a version this build does not read.
    #[error("{}: {message}", path.display())]
    Incompatible {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Writing the figures failed.
    #[error(transparent)]
    Plot(#[from] crate::Error),
}

impl ReportError {
    /// [`ReportError::NotMcap`] of `path`, with the reader's `message`.
    pub(crate) fn not_mcap(path: &Path, message: String) -> Self {
        Self::NotMcap {
            path: path.to_path_buf(),
            message,
        }
    }
}

/// The bytes of the log at `path`.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, ReportError> {
    std::fs::read(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The major version of the log format this build reads.
pub const LOG_FORMAT_MAJOR: &str = "0";

/// A logged run: every message, decoded, per topic.
#[derive(Debug, Default)]
pub struct Log {
    /// Topic → (time s, JSON message).
    pub topics: BTreeMap<String, Vec<(f64, Value)>>,
    /// The run's metadata (`trocar.run`, with `trocar.clock`'s `clock`,
    /// `start_epoch_ns` and `start_time`).
    pub metadata: BTreeMap<String, String>,
    /// Topic → schema name (`trocar.JointState`, …).
    pub schemas: BTreeMap<String, String>,
    /// Attachments: name (the file's path when logged) → contents.
    pub attachments: BTreeMap<String, Vec<u8>>,
}

/// Reads a trocar MCAP log.
///
/// # Errors
/// [`ReportError`]: unreadable, not MCAP or truncated, not trocar's, or of
/// an incompatible version.
pub fn read_log(path: &Path) -> Result<Log, ReportError> {
    let bytes = read_bytes(path)?;
    let not_mcap = |m: String| ReportError::not_mcap(path, m);
    let mut log = Log::default();
    let mut profile = None;
    for r in mcap::read::LinearReader::new(&bytes).map_err(|e| not_mcap(e.to_string()))? {
        match r.map_err(|e| not_mcap(e.to_string()))? {
            mcap::records::Record::Header(h) => profile = Some(h.profile),
            mcap::records::Record::Metadata(m) if m.name == "trocar.run" => {
                log.metadata.extend(m.metadata);
            }
            // How the records are stamped (at the file's end): a wall-clock
            // run's are in epoch time from its start.
            mcap::records::Record::Metadata(m) if m.name == "trocar.clock" => {
                log.metadata.extend(m.metadata);
            }
            mcap::records::Record::Attachment { header, data, .. } => {
                log.attachments.insert(header.name, data.into_owned());
            }
            _ => {}
        }
    }
    if profile.as_deref() != Some("trocar") {
        return Err(ReportError::Incompatible {
            path: path.to_path_buf(),
            message: format!(
                "MCAP profile {profile:?}: not a trocar log (trocar writes profile \"trocar\")"
            ),
        });
    }
    let version = log
        .metadata
        .get("trocar_version")
        .cloned()
        .unwrap_or_default();
    if version.split('.').next() != Some(LOG_FORMAT_MAJOR) {
        return Err(ReportError::Incompatible {
            path: path.to_path_buf(),
            message: format!(
                "written by trocar {version:?}; this build reads logs of trocar {LOG_FORMAT_MAJOR}.x"
            ),
        });
    }
    // Times from the run's start, whatever the clock.
    let start_ns: u64 = log
        .metadata
        .get("start_epoch_ns")
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    for m in mcap::MessageStream::new(&bytes).map_err(|e| not_mcap(e.to_string()))? {
        let m = m.map_err(|e| not_mcap(e.to_string()))?;
        let Ok(v) = serde_json::from_slice::<Value>(&m.data) else {
            continue;
        };
        if let Some(s) = &m.channel.schema {
            log.schemas
                .entry(m.channel.topic.clone())
                .or_insert_with(|| s.name.clone());
        }
        #[allow(clippy::cast_precision_loss)]
        let t = m.log_time.saturating_sub(start_ns) as f64 * 1e-9;
        log.topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push((t, v));
    }
    Ok(log)
}

fn series_of(
    points: &[(f64, Value)],
    field: impl Fn(&Value) -> Option<f64>,
    scale: f64,
    label: &str,
) -> Series {
    Series {
        label: label.to_string(),
        points: points
            .iter()
            .filter_map(|(t, v)| field(v).map(|y| (*t, y * scale)))
            .collect(),
    }
}

fn metric(name: &'static str) -> impl Fn(&Value) -> Option<f64> {
    move |v| v["values"][name].as_f64()
}

/// Writes the report's PNGs for `log` into `dir` and returns their paths.
///
/// # Errors
/// When a figure cannot be written.
pub fn write_report(log: &Log, dir: &Path) -> ExpResult<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let mut files = Vec::new();
    let short = |topic: &str| topic.splitn(3, '/').nth(2).unwrap_or(topic).to_string();
    let trackers: Vec<(&String, &Vec<(f64, Value)>)> = log
        .topics
        .iter()
        .filter(|(_, v)| {
            v.first()
                .is_some_and(|(_, m)| m["values"]["rcm_error_m"].is_number())
        })
        .collect();
    let panel = |title: &str, y: &str, series: Vec<Series>| Panel {
        title: title.to_string(),
        x_label: "time [s]".into(),
        y_label: y.to_string(),
        series,
        markers: None,
        guides: vec![],
        log_y: false,
    };
    // One series per topic of the metric `name`, scaled.
    let each = |topics: &[(&String, &Vec<(f64, Value)>)], name: &'static str, scale: f64| {
        topics
            .iter()
            .map(|(k, v)| series_of(v, metric(name), scale, &short(k)))
            .collect::<Vec<Series>>()
    };
    if !trackers.is_empty() {
        let rcm = each(&trackers, "rcm_error_m", 1e3);
        let tip = each(&trackers, "tip_error_m", 1e3);
        let f = dir.join("rcm-and-tracking-error.png");
        write_panels(
            &f,
            "RCM error and tip tracking error",
            &[
                panel("RCM error (trocar point to shaft)", "[mm]", rcm),
                panel("tip tracking error", "[mm]", tip),
            ],
            1,
            (1000, 360),
        )?;
        files.push(f);
        let mut path_panels = Vec::new();
        for (k, v) in trackers.iter().filter(|(_, v)| {
            v.first()
                .is_some_and(|(_, m)| m["values"]["tip_x_m"].is_number())
        }) {
            for (a, b, name) in [("tip_x_m", "tip_y_m", "x–y"), ("tip_x_m", "tip_z_m", "x–z")] {
                let pts = v
                    .iter()
                    .filter_map(|(_, m)| {
                        Some((
                            m["values"][a].as_f64()? * 1e3,
                            m["values"][b].as_f64()? * 1e3,
                        ))
                    })
                    .collect();
                path_panels.push(Panel {
                    title: format!("{}: tip path {name} (RCM frame)", short(k)),
                    x_label: format!("{} [mm]", &a[4..5]),
                    y_label: format!("{} [mm]", &b[4..5]),
                    series: vec![Series {
                        label: "tip".into(),
                        points: pts,
                    }],
                    markers: None,
                    guides: vec![],
                    log_y: false,
                });
            }
        }
        if !path_panels.is_empty() {
            let f = dir.join("tip-path.png");
            write_panels(&f, "tip path", &path_panels, 2, (560, 440))?;
            files.push(f);
        }
    }
    // Several robots: each supervisor's distance to the nearest other shaft.
    let shafts: Vec<Series> = log
        .topics
        .iter()
        .filter(|(_, v)| {
            v.iter()
                .any(|(_, m)| m["values"]["shaft_distance_m"].is_number())
        })
        .map(|(k, v)| series_of(v, metric("shaft_distance_m"), 1e3, &short(k)))
        .collect();
    if !shafts.is_empty() {
        let f = dir.join("shaft-distances.png");
        let mut p = panel(
            "distance to the nearest other robot's shaft",
            "[mm]",
            shafts,
        );
        p.guides = vec![10.0];
        write_panels(
            &f,
            "instrument shafts (dashed: the default 10 mm margin)",
            &[p],
            1,
            (1000, 360),
        )?;
        files.push(f);
    }
    // A physics driver's abdominal wall: the force on it and how far the
    // shaft pushed it.
    let walls: Vec<(&String, &Vec<(f64, Value)>)> = log
        .topics
        .iter()
        .filter(|(_, v)| {
            v.first()
                .is_some_and(|(_, m)| m["values"]["trocar_displacement_m"].is_number())
        })
        .collect();
    if !walls.is_empty() {
        let force = each(&walls, "trocar_force_n", 1.0);
        let shift = each(&walls, "trocar_displacement_m", 1e3);
        let f = dir.join("trocar-force.png");
        write_panels(
            &f,
            "the abdominal wall at the trocar",
            &[
                panel("lateral force on the wall", "[N]", force),
                panel("wall displacement at the trocar", "[mm]", shift),
            ],
            1,
            (1000, 360),
        )?;
        files.push(f);
    }
    for (k, v) in log
        .topics
        .iter()
        .filter(|(_, v)| v.first().is_some_and(|(_, m)| m["position"].is_array()))
    {
        let n = v[0].1["position"].as_array().map_or(0, Vec::len);
        let joint = |field: &'static str, i: usize| move |m: &Value| m[field][i].as_f64();
        let pos = (0..n)
            .map(|i| series_of(v, joint("position", i), 1.0, &format!("joint {}", i + 1)))
            .collect();
        let vel = (0..n)
            .map(|i| series_of(v, joint("velocity", i), 1.0, &format!("joint {}", i + 1)))
            .collect();
        let name = short(k).replace('/', ".");
        let f = dir.join(format!("joints-{name}.png"));
        write_panels(
            &f,
            &format!("{}: joints", short(k)),
            &[
                panel("positions", "[rad]", pos),
                panel("velocities", "[rad/s]", vel),
            ],
            1,
            (1000, 360),
        )?;
        files.push(f);
    }
    // The camera views: a contact sheet per image topic.
    for (topic, frames) in &log.topics {
        let image = log
            .schemas
            .get(topic)
            .is_some_and(|s| s == "foxglove.CompressedImage" || s == "foxglove.RawImage");
        if !image {
            continue;
        }
        let name = short(topic).replace('/', ".");
        let f = dir.join(format!("frames-{name}.png"));
        let title = format!(
            "{}: {} of its {} frames",
            short(topic),
            frames.len().min(12),
            frames.len()
        );
        if crate::contact_sheet::write_sheet(frames, &title, &f)? {
            files.push(f);
        }
    }
    // The 3D view: the robots, their trocars and shafts as Foxglove draws them.
    let f = dir.join("room.png");
    if crate::room_view::write_room(log, &f)? {
        files.push(f);
    }
    Ok(files)
}
