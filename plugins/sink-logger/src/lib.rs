//! `sink-logger`: writes every message on its bound inputs to an MCAP file
//! (`run.mcap`: JSON messages with a JSON Schema per type, which Foxglove
//! opens natively; the workspace file and robot models attached) and to CSV
//! files, one per port, named after the key it is bound to
//! (`trocar/ws/arm/joint_state` → `arm.joint_state.csv`), with headers MATLAB
//! and pandas read directly (`time_s,q1,…`). Sixteen inputs `in0`…`in15`
//! take any message type; unbound ones are ignored. Numbers are written by
//! ryu in the shortest form that reads back to the same bits, so two
//! identical runs give identical files.
//!
//! Nothing is formatted on the control loop: each step's messages are
//! copied into reused buffers and handed to two writer threads, one for
//! the MCAP (JSON, compression, the robots' frames) and one for the CSV
//! files.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{Event, Log, Message, Metrics};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    dir: Option<String>,
    /// Write `run.mcap` (default true).
    mcap: Option<bool>,
    /// Write CSV files (default true).
    csv: Option<bool>,
    /// Warn (once) when the CSV files pass this many MB (default 100).
    csv_warn_mb: Option<f64>,
    /// Messages the MCAP queue holds before it drops (default 65536).
    queue: Option<usize>,
    /// MCAP chunk compression: "zstd" (default) or "none".
    compression: Option<String>,
    /// A write failure faults the logger (with the instance's `safety =
    /// true`, its robot goes to HOLD) instead of ending that file with a
    /// warning (default false).
    #[serde(default)]
    required: bool,
    /// Draw the robot in Foxglove: the input (e.g. "in0") that carries its
    /// JointState; the robot comes from `[robot]`.
    frames_from: Option<String>,
    /// Serve the live view on this address (Foxglove WebSocket protocol).
    live: Option<String>,
    /// Draw these robots (any of the workspace's): robot name → the input
    /// that carries its JointState.
    #[serde(default)]
    draw: BTreeMap<String, String>,
    robot: Option<trocar_plugin_api::config::RobotConfig>,
}

mod csv;
mod csv_writer;
#[doc(hidden)]
pub mod foxglove_image;
#[doc(hidden)]
pub mod foxglove_log;
#[doc(hidden)]
pub mod frames;
#[doc(hidden)]
pub mod live;
#[doc(hidden)]
pub mod mcap_writer;
use mcap_writer::{McapSink, Payload, Record};

/// The number of inputs.
pub const INPUTS: u32 = 16;

/// The logger.
#[derive(Debug)]
pub struct Logger {
    dir: PathBuf,
    keys: BTreeMap<u32, String>,
    /// The CSV writer thread (`None`: no CSV, or the files ended).
    csv: Option<CsvSink>,
    mcap: Option<McapSink>,
    /// Port → its topic's index in `keys` order.
    topics: BTreeMap<u32, u32>,
    /// The size past which the logger warns, once (`u64::MAX`: warned).
    csv_warn_bytes: u64,
    /// Steps so far, and the run's planned steps (for the CSV estimate).
    steps: u64,
    planned_steps: Option<u64>,
    /// Whether a write failure faults the logger.
    required: bool,
    /// Plugins' log lines written so far (`supervisor/log` repeats them).
    log_lines: foxglove_log::LogLines,
    /// Whether the run is on the wall clock (its log is stamped in epoch
    /// time from the first step on).
    wall: bool,
    /// The run's start, ns since the Unix epoch (0 until the first step
    /// of a wall-clock run, and on the simulated clock).
    epoch_ns: u64,
}

/// After this many steps the logger estimates the CSV files' size at the
/// end of the run (and warns then if it passes `csv_warn_mb`).
const CSV_ESTIMATE_STEPS: u64 = 20;

use csv_writer::CsvSink;

/// `csv_warn_mb` in bytes (default 100 MB).
fn csv_warn_bytes(mb: Option<f64>) -> Result<u64, String> {
    match mb {
        None => Ok(100_000_000),
        Some(m) if m.is_finite() && m >= 0.0 =>
        {
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss,
                reason = "checked finite and ≥ 0"
            )]
            Ok((m * 1e6) as u64)
        }
        Some(m) => Err(format!("csv_warn_mb = {m}: give a size in MB, 0 or more")),
    }
}

/// Now, ns since the Unix epoch (0 if the system clock is before it).
fn epoch_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl Logger {
    /// A CSV file could not be written: with `required`, the logger
    /// faults; else the CSV files end here, with a warning.
    fn csv_failed(&mut self, why: &str) -> Result<(), String> {
        if self.required {
            return Err(format!("cannot write a CSV file: {why} (required = true)"));
        }
        eprintln!(
            "sink-logger: cannot write a CSV file: {why}; the CSV files end here, the run goes on"
        );
        Ok(())
    }
}

impl Plugin for Logger {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        if let Some(d) = &c.dir {
            let p = std::path::Path::new(d);
            if p.is_absolute()
                || p.components()
                    .any(|c| matches!(c, std::path::Component::ParentDir))
            {
                return Err(format!(
                    "dir = \"{d}\" leaves the run directory: write a relative path without `..`"
                ));
            }
        }
        if let Some(q) = c.queue
            && !(1..=1 << 24).contains(&q)
        {
            return Err(format!(
                "queue = {q}: the MCAP queue holds 1 to {} messages (default 65536)",
                1 << 24
            ));
        }
        let compression = match c.compression.as_deref() {
            None | Some("zstd") => Some(mcap::Compression::Zstd),
            Some("none") => None,
            Some(other) => {
                return Err(format!(
                    "compression = \"{other}\": the MCAP's chunks are compressed with \"zstd\" (the default) or not at all (\"none\")"
                ));
            }
        };
        let dir = c
            .dir
            .as_ref()
            .map_or_else(|| c.run.dir.clone(), |d| c.run.dir.join(d));
        std::fs::create_dir_all(&dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let mut keys = BTreeMap::new();
        for (port, key) in &c.run.inputs {
            let Some(i) = port.strip_prefix("in").and_then(|n| n.parse::<u32>().ok()) else {
                return Err(format!("unexpected input `{port}`"));
            };
            keys.insert(i, key.clone());
        }
        let mcap = if c.mcap.unwrap_or(true) {
            let mut meta = BTreeMap::new();
            meta.insert("workspace".to_string(), c.run.workspace.clone());
            if let Some(w) = &c.run.workspace_file {
                meta.insert("workspace_file".to_string(), w.display().to_string());
            }
            meta.insert("rate_hz".to_string(), c.run.rate_hz.to_string());
            meta.insert(
                "trocar_version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            );
            let mut attach: Vec<PathBuf> = c.run.workspace_file.iter().cloned().collect();
            attach.extend(c.run.robot_models.iter().cloned());
            let frames = drawn(&c, &keys)?;
            let live = match &c.live {
                Some(addr) => {
                    let l = live::Live::start(addr, &c.run.workspace)?;
                    eprintln!(
                        "sink-logger: live view on ws://{} (Foxglove: Open connection → Foxglove WebSocket)",
                        l.addr
                    );
                    Some(l)
                }
                None => None,
            };
            let mut sink = McapSink::open(
                &dir.join("run.mcap"),
                c.queue.unwrap_or(65_536),
                meta,
                &attach,
                mcap_writer::Views { frames, live },
                keys.values().cloned().collect(),
                compression,
            )?;
            sink.wait_when_full = c.run.simulated();
            Some(sink)
        } else {
            if c.live.is_some() {
                return Err(
                    "live needs the MCAP writer (mcap = true): it serves what the log holds".into(),
                );
            }
            None
        };
        // Topic indices follow `keys`' order, as given to the writer.
        let topics = keys
            .keys()
            .enumerate()
            .map(|(i, p)| (*p, u32::try_from(i).unwrap_or(u32::MAX - 1)))
            .collect();
        let csv = if c.csv.unwrap_or(true) {
            let mut sink = CsvSink::start(dir.clone(), keys.clone(), c.queue.unwrap_or(65_536))?;
            sink.wait_when_full = c.run.simulated();
            Some(sink)
        } else {
            None
        };
        Ok(Self {
            dir,
            keys,
            csv,
            mcap,
            topics,
            csv_warn_bytes: csv_warn_bytes(c.csv_warn_mb)?,
            steps: 0,
            planned_steps: c
                .run
                .duration_s
                .filter(|d| d.is_finite() && *d > 0.0)
                .map(|d| {
                    #[allow(
                        clippy::cast_possible_truncation,
                        clippy::cast_sign_loss,
                        reason = "a positive duration of at most 1e7 s"
                    )]
                    let n = (d * c.run.rate_hz).round().max(1.0) as u64;
                    n
                }),
            required: c.required,
            log_lines: foxglove_log::LogLines::default(),
            wall: !c.run.simulated(),
            epoch_ns: 0,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        if self.wall && self.epoch_ns == 0 {
            // The run's clock started `now_ns` ago: its start in epoch time
            // (within the microseconds between the two readings).
            self.epoch_ns = epoch_now_ns().saturating_sub(ctx.now_ns()).max(1);
            if let Some(m) = &self.mcap {
                m.set_start_epoch(self.epoch_ns);
            }
        }
        for port in self.keys.keys() {
            let Some((bytes, true)) = ctx.read_bytes(*port)? else {
                continue;
            };
            let (t, time_ns) = msg_time(bytes);
            // Plugins' log lines: each new one as a foxglove.Log on /log
            // (not the repeating window itself), and a row of the CSV.
            let fresh;
            let bytes = if t == Log::TYPE_ID {
                let lines = self.log_lines.fresh(bytes);
                if lines.is_empty() {
                    continue;
                }
                if let Some(m) = &mut self.mcap {
                    for l in &lines {
                        m.send(Record {
                            topic: mcap_writer::LOG_TOPIC,
                            time_ns: l.time_ns,
                            payload: log_payload(foxglove_log::json(
                                l.time_ns.saturating_add(self.epoch_ns),
                                l.level.foxglove(),
                                &l.source,
                                &l.text,
                            )),
                        });
                    }
                }
                fresh = Log { time_ns, lines }.encode();
                &fresh[..]
            } else {
                if let Some(m) = &mut self.mcap {
                    let mut buf = m.buffer();
                    buf.extend_from_slice(bytes);
                    m.send(Record {
                        topic: self.topics[port],
                        time_ns,
                        payload: Payload::Trocar(buf),
                    });
                    if t == Event::TYPE_ID
                        && let Some((time_ns, text)) =
                            foxglove_log::event_json(bytes, self.epoch_ns)
                    {
                        m.send(Record {
                            topic: mcap_writer::LOG_TOPIC,
                            time_ns,
                            payload: log_payload(text),
                        });
                    }
                }
                bytes
            };
            if let Some(c) = &mut self.csv {
                c.send(*port, bytes);
            }
        }
        if let Some(c) = &mut self.csv {
            c.flush();
        }
        if self.csv.as_ref().is_some_and(CsvSink::stopped)
            && let Some(mut c) = self.csv.take()
        {
            let why = c
                .close()
                .err()
                .unwrap_or_else(|| "the CSV writer stopped".into());
            self.csv_failed(&why)?;
        }
        self.steps += 1;
        if self
            .planned_steps
            .is_some_and(|total| self.steps == CSV_ESTIMATE_STEPS.min(total))
            && let Some(c) = &mut self.csv
        {
            // Once a run: what the first steps wrote, to estimate from.
            c.sync();
        }
        let csv_bytes = self.csv.as_ref().map_or(0, CsvSink::bytes);
        if let Some(total) = self.planned_steps
            && self.steps == CSV_ESTIMATE_STEPS.min(total)
            && self.csv_warn_bytes != u64::MAX
        {
            // The size at the end if every cycle writes what these did.
            #[allow(clippy::cast_precision_loss, reason = "an estimate")]
            let estimate = csv_bytes as f64 * total as f64 / self.steps as f64;
            #[allow(clippy::cast_precision_loss, reason = "an estimate")]
            if estimate > self.csv_warn_bytes as f64 {
                ctx.warn(&format!(
                    "the CSV files in {} will reach about {:.3} MB by the end of this run \
                     ({total} cycles; {:.3} MB after the first {}); set csv = false in this \
                     logger's config to write run.mcap only (csv_warn_mb sets this threshold, \
                     now {} MB)",
                    self.dir.display(),
                    estimate / 1e6,
                    csv_bytes as f64 / 1e6,
                    self.steps,
                    self.csv_warn_bytes as f64 / 1e6,
                ));
                self.csv_warn_bytes = u64::MAX;
            }
        }
        if csv_bytes > self.csv_warn_bytes {
            ctx.warn(&format!(
                "the CSV files in {} passed {} MB at t = {:.1} s and grow with every cycle; \
                 set csv = false in this logger's config to write run.mcap only \
                 (csv_warn_mb sets this threshold)",
                self.dir.display(),
                self.csv_warn_bytes as f64 / 1e6,
                ctx.now_ns() as f64 * 1e-9
            ));
            self.csv_warn_bytes = u64::MAX;
        }
        if self.mcap.as_ref().is_some_and(McapSink::stopped)
            && let Some(mut m) = self.mcap.take()
        {
            let why = m
                .close()
                .err()
                .unwrap_or_else(|| "the writer stopped".into());
            let what = format!("cannot write {}: {why}", m.path.display());
            if self.required {
                return Err(format!("{what} (required = true)"));
            }
            eprintln!("sink-logger: {what}; the MCAP log ends here, the run goes on");
        }
        // Published every step, the MCAP written or not (a `safety = true`
        // logger whose MCAP ended must not look stale).
        let (queued, written, dropped) = match &mut self.mcap {
            Some(m) => {
                m.flush();
                (
                    m.sent,
                    m.written.load(std::sync::atomic::Ordering::Relaxed),
                    m.dropped,
                )
            }
            None => (0, 0, 0),
        };
        #[allow(clippy::cast_precision_loss)]
        let values = vec![
            ("mcap_queued".to_string(), queued as f64),
            ("mcap_written".to_string(), written as f64),
            ("mcap_dropped".to_string(), dropped as f64),
            (
                "csv_values_left_out".to_string(),
                self.csv.as_ref().map_or(0, CsvSink::left_out) as f64,
            ),
            (
                "csv_dropped".to_string(),
                self.csv.as_ref().map_or(0, |c| c.dropped) as f64,
            ),
        ];
        ctx.write(
            ports::metrics,
            &Metrics {
                time_ns: ctx.now_ns(),
                values,
            },
        )?;
        Ok(())
    }
}

/// The robots to draw: `draw`'s, and the instance's own with `frames_from`.
fn drawn(c: &Config, keys: &BTreeMap<u32, String>) -> Result<Vec<frames::Frames>, String> {
    let mut wanted: Vec<(trocar_plugin_api::config::RobotConfig, &String)> = Vec::new();
    if let Some(port) = &c.frames_from {
        let robot = c.robot.clone().ok_or(
            "frames_from needs a robot: set `robot = \"<name>\"` on the logger instance, or use draw = { <robot> = \"<input>\" }",
        )?;
        wanted.push((robot, port));
    }
    for (name, port) in &c.draw {
        let robot = c.run.robots.get(name).cloned().ok_or_else(|| {
            let known: Vec<&str> = c.run.robots.keys().map(String::as_str).collect();
            format!(
                "draw: no robot `{name}` in this workspace (its robots: {})",
                known.join(", ")
            )
        })?;
        if wanted.iter().any(|(r, _)| r.name == robot.name) {
            return Err(format!("draw: robot `{name}` is drawn twice"));
        }
        wanted.push((robot, port));
    }
    let mut out = Vec::new();
    for (i, (robot, port)) in wanted.into_iter().enumerate() {
        let key = port
            .strip_prefix("in")
            .and_then(|n| n.parse::<u32>().ok())
            .and_then(|p| keys.get(&p))
            .ok_or_else(|| {
                format!(
                    "draw {}: \"{port}\" is not a bound input of this logger (bind its joint state to it)",
                    robot.name
                )
            })?;
        let index = keys.values().position(|k| k == key).unwrap_or(0);
        out.push(frames::Frames::new(
            &robot,
            u32::try_from(index).unwrap_or(0),
            u32::try_from(i).unwrap_or(0),
        )?);
    }
    Ok(out)
}

fn log_payload(text: String) -> Payload {
    Payload::Json {
        schema: foxglove_log::SCHEMA_NAME,
        schema_json: foxglove_log::SCHEMA,
        text,
    }
}

/// The type id and time of an encoded message (all types start their
/// payload with the time).
fn msg_time(bytes: &[u8]) -> (u8, u64) {
    let t = bytes.get(2).copied().unwrap_or(0);
    let time = bytes
        .get(8..16)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map_or(0, u64::from_le_bytes);
    (t, time)
}

impl Drop for Logger {
    fn drop(&mut self) {
        if let Some(c) = &mut self.csv {
            if let Err(e) = c.close() {
                eprintln!("sink-logger: the CSV files: {e}");
            }
            if c.dropped > 0 {
                eprintln!(
                    "sink-logger: the CSV files lack {} rows (DROPPED: the queue was full)",
                    c.dropped
                );
            }
        }
        if let Some(m) = &mut self.mcap {
            // Drop cannot report: the summary goes to stderr for people.
            match m.close() {
                Ok(_) if m.dropped == 0 => {}
                Ok(n) => eprintln!(
                    "sink-logger: {} ({n} messages, {} DROPPED: the queue was full)",
                    m.path.display(),
                    m.dropped
                ),
                Err(e) => eprintln!("sink-logger: {}: {e}", m.path.display()),
            }
        }
    }
}

export_plugin! {
    plugin: Logger,
    name: "sink-logger",
    kind: Sink,
    ports: [
        input "in0": Any, input "in1": Any, input "in2": Any, input "in3": Any,
        input "in4": Any, input "in5": Any, input "in6": Any, input "in7": Any,
        input "in8": Any, input "in9": Any, input "in10": Any, input "in11": Any,
        input "in12": Any, input "in13": Any, input "in14": Any, input "in15": Any,
        output metrics: Metrics,
    ],
    config: [
        dir: string, "a sub-directory of the run's directory to write in";
        mcap: bool, "write run.mcap (default true)";
        csv: bool, "write CSV files (default true)";
        csv_warn_mb: float = 100.0, "warn once when the CSV files will pass this size (estimated after 20 cycles from the run's length) or pass it", unit "MB";
        queue: int, "messages the MCAP queue holds before it drops (default 65536)";
        compression: string = "zstd", "MCAP chunk compression: \"zstd\" or \"none\"";
        required: bool = false, "a write failure faults the logger instead of ending that file with a warning";
        frames_from: string, "the input (e.g. \"in0\") with the instance robot's JointState: draw it (/tf, /scene)";
        draw: table, "robots to draw in Foxglove: { <robot> = \"<input with its JointState>\" }";
        live: string, "serve the live view on host:port (Foxglove WebSocket; trocar run --foxglove sets it)";
    ],
}
