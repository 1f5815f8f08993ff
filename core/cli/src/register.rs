//! `trocar register trocar | robot`: surgical navigation's registrations
//! from a tracker's poses (a CSV, or live over OpenIGTLink).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::{Args, Subcommand, ValueEnum};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use trocar_igtl::register::{self, Pose};
use trocar_igtl::{Connection, Content, Limits};

use crate::error::{CliError, CliResult};

/// `trocar register …`.
#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// The trocar point from an instrument (or pointer) pivoted through the
    /// incision, tracked by an optical tracker.
    Trocar(TrocarArgs),
    /// The tracker-to-robot-base transform from paired points.
    Robot(RobotArgs),
}

/// The tool axis along the shaft.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum Axis {
    /// The tool frame's x axis.
    X,
    /// y.
    Y,
    /// z (the default: trocar's effector convention).
    Z,
}

/// `trocar register trocar`.
#[derive(Debug, Args)]
pub(crate) struct TrocarArgs {
    /// Tracked poses: a CSV with columns x_mm, y_mm, z_mm, qw, qx, qy, qz
    /// (any order; others ignored), one row per sample.
    #[arg(long, conflicts_with = "igtl")]
    poses: Option<PathBuf>,
    /// Record live from an OpenIGTLink server (a tracker, PLUS, 3D Slicer):
    /// HOST:PORT; TRANSFORM or POSITION messages of --device.
    #[arg(long, value_name = "HOST:PORT", requires = "device")]
    igtl: Option<String>,
    /// The tracked tool's device name on OpenIGTLink.
    #[arg(long)]
    device: Option<String>,
    /// Samples to record live.
    #[arg(long, default_value_t = 200)]
    samples: usize,
    /// Give up recording after this long [s].
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
    /// The shaft's axis in the tool's frame.
    #[arg(long, value_enum, default_value_t = Axis::Z)]
    axis: Axis,
    /// A pointer whose tip rests at the incision (pivot calibration: the
    /// pivot point and the tip in the pointer's frame) instead of shaft
    /// lines through it.
    #[arg(long)]
    pivot: bool,
    /// Residuals up to this are never outliers [mm] (the tracker's noise).
    #[arg(long, default_value_t = 0.5)]
    inlier_mm: f64,
    /// The tracker-to-robot transform (`trocar register robot --json`'s
    /// output): the point is given in the robot's base frame.
    #[arg(long, value_name = "JSON")]
    to_robot: Option<PathBuf>,
    /// One JSON object: point_m, rms_mm, samples, rejected, spread_deg,
    /// frame, verdict (and tip_mm with --pivot).
    #[arg(long)]
    json: bool,
    /// Store the point in this workspace file as the robot's
    /// `trocar = { point = [x, y, z] }` (needs --to-robot and --robot);
    /// the RCM controller and the tracker then use it instead of the start
    /// pose. The file's comments and layout are kept.
    #[arg(long, value_name = "WORKSPACE", requires_all = ["robot", "to_robot"])]
    write: Option<PathBuf>,
    /// The workspace's robot whose trocar it is (with --write).
    #[arg(long, value_name = "NAME")]
    robot: Option<String>,
}

/// `trocar register robot`.
#[derive(Debug, Args)]
pub(crate) struct RobotArgs {
    /// Paired points: a CSV with columns tracker_x_mm, tracker_y_mm,
    /// tracker_z_mm (the marker, tracked) and robot_x_m, robot_y_m,
    /// robot_z_m (the same point by the robot's kinematics, base frame).
    #[arg(long)]
    pairs: PathBuf,
    /// Residuals up to this are never outliers [mm].
    #[arg(long, default_value_t = 0.5)]
    inlier_mm: f64,
    /// One JSON object: transform (16 numbers, row-major, metres),
    /// rms_mm, samples, rejected.
    #[arg(long)]
    json: bool,
}

pub(crate) fn run(cmd: &Command) -> CliResult {
    match cmd {
        Command::Trocar(a) => trocar(a),
        Command::Robot(a) => robot(a),
    }
}

/// A CSV's columns by name: `(header, rows)` with the named columns'
/// values in `names` order.
fn read_columns(path: &Path, names: &[&str]) -> CliResult<Vec<Vec<f64>>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError(format!("{}: {e}", path.display())))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| CliError(format!("{}: empty; it needs a header row", path.display())))?;
    let cols: Vec<String> = header
        .split(',')
        .map(|h| h.trim().trim_matches('"').to_string())
        .collect();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            cols.iter().position(|c| c == n).ok_or_else(|| {
                CliError(format!(
                    "{}: no column {n} (it needs {}; it has {})",
                    path.display(),
                    names.join(", "),
                    cols.join(", ")
                ))
            })
        })
        .collect::<CliResult<_>>()?;
    let mut rows = Vec::new();
    for (i, l) in lines {
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        let row = idx
            .iter()
            .zip(names)
            .map(|(&k, n)| {
                cells
                    .get(k)
                    .and_then(|c| c.parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        CliError(format!(
                            "{}:{}: column {n}: {:?} is not a number",
                            path.display(),
                            i + 1,
                            cells.get(k).copied().unwrap_or("")
                        ))
                    })
            })
            .collect::<CliResult<Vec<f64>>>()?;
        rows.push(row);
    }
    Ok(rows)
}

fn pose_of(row: &[f64]) -> CliResult<Pose> {
    let q = Quaternion::new(row[3], row[4], row[5], row[6]);
    if q.norm() < 1e-9 {
        return Err(CliError("a quaternion of zero length".into()));
    }
    let r = UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner();
    Ok((r, Vector3::new(row[0], row[1], row[2])))
}

/// Records `n` poses of `device` from an OpenIGTLink server.
fn record(addr: &str, device: &str, n: usize, timeout: f64, quiet: bool) -> CliResult<Vec<Pose>> {
    let deadline = Instant::now() + Duration::from_secs_f64(timeout.max(0.1));
    // A tracker's server may still be starting: retry until the deadline.
    let mut said = false;
    let mut c = loop {
        match Connection::connect(addr, Duration::from_secs(2), Limits::default()) {
            Ok(c) => break c,
            Err(e) if Instant::now() >= deadline => return Err(CliError(format!("--igtl {e}"))),
            Err(_) => {
                if !said && !quiet {
                    eprintln!("waiting for the OpenIGTLink server at {addr}…");
                    said = true;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    };
    let mut poses = Vec::new();
    let mut other = std::collections::BTreeSet::new();
    while poses.len() < n && Instant::now() < deadline {
        let m = match c.receive() {
            Ok(Some(m)) => m,
            Ok(None) | Err(trocar_igtl::Error::Refused(_)) => continue,
            Err(e) => return Err(CliError(format!("--igtl {addr}: {e}"))),
        };
        if m.device != device {
            other.insert(m.device.clone());
            continue;
        }
        let pose = match m.content {
            Content::Transform(t) => (
                Matrix3::new(
                    t[0][0], t[0][1], t[0][2], t[1][0], t[1][1], t[1][2], t[2][0], t[2][1], t[2][2],
                )
                .cast::<f64>(),
                Vector3::new(t[0][3], t[1][3], t[2][3]).cast::<f64>(),
            ),
            Content::Position {
                position: p,
                quaternion: q,
            } => {
                let row = [p[0], p[1], p[2], q[3], q[0], q[1], q[2]].map(f64::from);
                pose_of(&row)?
            }
            _ => continue,
        };
        poses.push(pose);
        if !quiet && poses.len() % 25 == 0 {
            eprintln!("recorded {} of {n} poses of {device}", poses.len());
        }
    }
    if poses.len() < n {
        return Err(CliError(format!(
            "--igtl {addr}: {} poses of \"{device}\" in {timeout} s, {n} asked for{}; {} messages refused",
            poses.len(),
            if other.is_empty() {
                String::new()
            } else {
                format!(
                    " (other devices seen: {})",
                    other.into_iter().collect::<Vec<_>>().join(", ")
                )
            },
            c.stats().refused
        )));
    }
    Ok(poses)
}

/// A transform from `register robot --json`: R and t (metres).
fn read_transform(path: &Path) -> CliResult<(Matrix3<f64>, Vector3<f64>)> {
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError(format!("{}: {e}", path.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| CliError(format!("{}: not JSON: {e}", path.display())))?;
    let m: Vec<f64> = v["transform"]
        .as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
        .unwrap_or_default();
    if m.len() != 16 {
        return Err(CliError(format!(
            "{}: needs \"transform\": 16 numbers, row-major (trocar register robot --json writes it)",
            path.display()
        )));
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    Ok((r, Vector3::new(m[3], m[7], m[11])))
}

fn trocar(a: &TrocarArgs) -> CliResult {
    let poses: Vec<Pose> = match (&a.poses, &a.igtl) {
        (Some(p), _) => read_columns(p, &["x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz"])?
            .iter()
            .map(|r| pose_of(r))
            .collect::<CliResult<_>>()?,
        (None, Some(addr)) => record(
            addr,
            a.device.as_deref().unwrap_or_default(),
            a.samples,
            a.timeout,
            a.json,
        )?,
        (None, None) => {
            return Err(CliError(
                "give the poses: --poses FILE.csv, or --igtl HOST:PORT --device NAME".into(),
            ));
        }
    };
    let axis = match a.axis {
        Axis::X => Vector3::x(),
        Axis::Y => Vector3::y(),
        Axis::Z => Vector3::z(),
    };
    let (fit, tip) = if a.pivot {
        let (tip, fit) =
            register::pivot(&poses, a.inlier_mm).map_err(|e| CliError(e.to_string()))?;
        (fit, Some(tip))
    } else {
        let lines: Vec<register::Line> = poses.iter().map(|(r, t)| (*t, r * axis)).collect();
        (
            register::trocar_point(&lines, a.inlier_mm).map_err(|e| CliError(e.to_string()))?,
            None,
        )
    };
    // mm in the tracker frame → m, in the robot's if asked.
    let mut point = fit.point / 1000.0;
    let frame = if let Some(p) = &a.to_robot {
        let (r, t) = read_transform(p)?;
        point = r * point + t;
        "robot base"
    } else {
        "tracker"
    };
    #[allow(clippy::cast_precision_loss, reason = "sample counts")]
    let share = fit.rejected as f64 / fit.samples as f64;
    let verdict = if share > 0.2 {
        format!(
            "check: {:.0} % of the samples were outliers; record again holding the tool steady in the tracker's view",
            share * 100.0
        )
    } else if fit.rms > 1.0 {
        format!(
            "check: an RMS residual of {:.2} mm is large for an optical tracker; is the tool's marker loose?",
            fit.rms
        )
    } else {
        "ok".to_string()
    };
    let mut written = None;
    if let (Some(ws), Some(name)) = (&a.write, &a.robot) {
        let room = write_trocar(ws, name, [point.x, point.y, point.z])?;
        written = Some(room);
        if !a.json {
            println!(
                "{}: robot `{name}`'s trocar.point written: [{:.5}, {:.5}, {:.5}] m (the room's frame)",
                ws.display(),
                room[0],
                room[1],
                room[2]
            );
        }
    }
    if a.json {
        let mut v = serde_json::json!({
            "point_m": [point.x, point.y, point.z],
            "rms_mm": fit.rms,
            "samples": fit.samples,
            "rejected": fit.rejected,
            "spread_deg": fit.spread_deg,
            "frame": frame,
            "verdict": verdict,
        });
        if let Some(t) = tip {
            v["tip_mm"] = serde_json::json!([t.x, t.y, t.z]);
        }
        if let Some(w) = written {
            v["written_m"] = serde_json::json!(w);
        }
        println!("{v}");
        return Ok(());
    }
    println!(
        "trocar point ({frame} frame): [{:.5}, {:.5}, {:.5}] m",
        point.x, point.y, point.z
    );
    println!(
        "  from {} samples ({} rejected as outliers), RMS residual {:.3} mm{}",
        fit.samples,
        fit.rejected,
        fit.rms,
        if a.pivot {
            String::new()
        } else {
            format!(", shafts within {:.1}° of their mean", fit.spread_deg)
        }
    );
    if let Some(t) = tip {
        println!(
            "  pointer tip in its frame: [{:.3}, {:.3}, {:.3}] mm",
            t.x, t.y, t.z
        );
    }
    println!("  verdict: {verdict}");
    Ok(())
}

/// Sets `[[robots]]` `name`'s `trocar.point` in the workspace file `ws` to
/// `p` (the robot's base frame) in the room's frame, and returns what it
/// wrote; keeps everything else of the file; written beside it and
/// renamed, so a failure leaves the file as it was.
fn write_trocar(ws: &Path, name: &str, p: [f64; 3]) -> CliResult<[f64; 3]> {
    let text = std::fs::read_to_string(ws)
        .map_err(|e| CliError(format!("--write {}: {e}", ws.display())))?;
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| CliError(format!("--write {}: not a TOML file: {e}", ws.display())))?;
    let robots = doc
        .get_mut("robots")
        .and_then(toml_edit::Item::as_array_of_tables_mut)
        .ok_or_else(|| {
            CliError(format!(
                "--write {}: no [[robots]] in the workspace",
                ws.display()
            ))
        })?;
    let names: Vec<String> = robots
        .iter()
        .filter_map(|r| {
            r.get("name")
                .and_then(toml_edit::Item::as_str)
                .map(str::to_string)
        })
        .collect();
    let robot = robots
        .iter_mut()
        .find(|r| r.get("name").and_then(toml_edit::Item::as_str) == Some(name))
        .ok_or_else(|| {
            CliError(format!(
                "--robot {name}: {} has no such robot (it has {})",
                ws.display(),
                names.join(", ")
            ))
        })?;
    // The point is in the robot's base frame; trocar.point is in the
    // room's: a robot placed by a `base` gets it applied.
    let p = match robot.get("base") {
        None => p,
        Some(b) => room_point(name, b, p)?,
    };
    let mut point = toml_edit::Array::new();
    for v in p {
        point.push(v);
    }
    match robot.get_mut("trocar") {
        Some(t) if t.is_table_like() => {
            if let Some(t) = t.as_table_like_mut() {
                t.insert("point", toml_edit::value(point));
            }
        }
        _ => {
            let mut t = toml_edit::InlineTable::new();
            t.insert("point", toml_edit::Value::Array(point));
            robot.insert("trocar", toml_edit::value(t));
        }
    }
    let tmp = ws.with_extension("toml.tmp");
    std::fs::write(&tmp, doc.to_string())
        .map_err(|e| CliError(format!("--write {}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, ws).map_err(|e| CliError(format!("--write {}: {e}", ws.display())))?;
    Ok(p)
}

/// `p` (the robot's base frame) in the room's, through the robot's `base`
/// item as the workspace writes it (an inline or a sub-table).
fn room_point(name: &str, base: &toml_edit::Item, p: [f64; 3]) -> CliResult<[f64; 3]> {
    let mut one = toml_edit::DocumentMut::new();
    one.insert("base", base.clone());
    let bad = |e: String| CliError(format!("--robot {name}: its base: {e}"));
    let table: toml::Table = one
        .to_string()
        .parse()
        .map_err(|e: toml::de::Error| bad(e.to_string()))?;
    let Some(toml::Value::Table(t)) = table.get("base") else {
        return Err(bad("not a table".into()));
    };
    let frame = trocar_kinematics::frame_from_table(
        std::path::Path::new("the robot's base in the workspace"),
        t,
    )
    .map_err(|e| bad(e.to_string()))?;
    let h = frame.to_homogeneous();
    Ok(std::array::from_fn(|r| {
        h[(r, 3)] + (0..3).map(|c| h[(r, c)] * p[c]).sum::<f64>()
    }))
}

fn robot(a: &RobotArgs) -> CliResult {
    let rows = read_columns(
        &a.pairs,
        &[
            "tracker_x_mm",
            "tracker_y_mm",
            "tracker_z_mm",
            "robot_x_m",
            "robot_y_m",
            "robot_z_m",
        ],
    )?;
    let tracker: Vec<Vector3<f64>> = rows
        .iter()
        .map(|r| Vector3::new(r[0], r[1], r[2]))
        .collect();
    let robot: Vec<Vector3<f64>> = rows
        .iter()
        .map(|r| Vector3::new(r[3], r[4], r[5]) * 1000.0)
        .collect();
    let fit =
        register::rigid(&tracker, &robot, a.inlier_mm).map_err(|e| CliError(e.to_string()))?;
    // Points in metres on both sides: the same R, t in metres.
    let m = register::row_major(&fit.rotation, &(fit.translation / 1000.0));
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "transform": m,
                "rms_mm": fit.rms,
                "samples": fit.samples,
                "rejected": fit.rejected,
            })
        );
        return Ok(());
    }
    println!("tracker → robot base (row-major, metres):");
    for r in 0..4 {
        println!(
            "  [{:>10.6} {:>10.6} {:>10.6} {:>10.6}]",
            m[4 * r],
            m[4 * r + 1],
            m[4 * r + 2],
            m[4 * r + 3]
        );
    }
    println!(
        "  from {} pairs ({} rejected as outliers), RMS residual {:.3} mm",
        fit.samples, fit.rejected, fit.rms
    );
    Ok(())
}
