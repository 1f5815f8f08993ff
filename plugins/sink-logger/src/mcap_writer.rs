//! The MCAP side of the logger: a writer thread behind a bounded queue, so
//! that writing never blocks the control loop. When the queue is full the
//! message is dropped and counted (the count is published and stored).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::AtomicBool;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;

use trocar_msg::{Message as _, json};

/// One message for the writer thread.
#[derive(Debug)]
pub struct Record {
    /// The MCAP topic: an index into the topics given to
    /// [`McapSink::open`] (an index, not a string: nothing to count or free
    /// across threads per message), or [`TF_TOPIC`].
    pub topic: u32,
    /// Time on the run's clock, ns (log and publish time: the writer adds
    /// the run's start in epoch time on the wall clock, see
    /// [`McapSink::set_start_epoch`]).
    pub time_ns: u64,
    /// What to write.
    pub payload: Payload,
}

/// The topic index of the derived Foxglove frames (`/tf`).
pub const TF_TOPIC: u32 = u32::MAX;

/// The topic index of the log lines (`/log`, `foxglove.Log`).
pub const LOG_TOPIC: u32 = u32::MAX - 1;

/// The topic index of the scene (`/scene`, `foxglove.SceneUpdate`).
pub const SCENE_TOPIC: u32 = u32::MAX - 2;

/// The topic index of the first drawn robot's named joint states
/// (`/<robot>/joint_states`); the next robots' count down from it.
pub const JOINTS_TOPIC: u32 = u32::MAX - 3;

/// The topic index of topic `i`'s camera calibration
/// (`<key>/calibration`) is `CALIBRATION_TOPIC - i`.
pub const CALIBRATION_TOPIC: u32 = u32::MAX - 2048;

fn derived_topic(t: crate::frames::Topic) -> u32 {
    match t {
        crate::frames::Topic::Tf => TF_TOPIC,
        crate::frames::Topic::Scene => SCENE_TOPIC,
        crate::frames::Topic::Joints(i) => JOINTS_TOPIC - i,
    }
}

/// A record's contents.
#[derive(Debug)]
pub enum Payload {
    /// An encoded trocar message (written as its JSON).
    Trocar(Vec<u8>),
    /// Ready JSON under a named schema (e.g. `foxglove.FrameTransforms`).
    Json {
        /// Schema name.
        schema: &'static str,
        /// Its JSON Schema.
        schema_json: &'static str,
        /// The message.
        text: String,
    },
}

/// What the writer thread makes besides the file: the robots drawn
/// (`/tf`, `/scene`, named joint states) and the live view.
#[derive(Debug, Default)]
pub struct Views {
    /// The drawn robots.
    pub frames: Vec<crate::frames::Frames>,
    /// The live server, if any.
    pub live: Option<crate::live::Live>,
}

/// The writer: a thread that owns the file.
#[derive(Debug)]
pub struct McapSink {
    shared: Arc<Shared>,
    batch: Vec<Record>,
    spare: Vec<Vec<u8>>,
    capacity: usize,
    in_flight: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<u64, String>>>,
    /// Messages dropped because the queue was full.
    pub dropped: u64,
    /// Messages queued.
    pub sent: u64,
    /// Messages written by the thread.
    pub written: Arc<AtomicU64>,
    /// The file.
    pub path: PathBuf,
    /// Wait for the writer instead of dropping (the simulated clock).
    pub wait_when_full: bool,
}

/// What the loop and the writer thread share. The loop appends a step's
/// batch under the lock (uncontended: the writer takes it all at once);
/// the writer polls every millisecond, so the loop never wakes a thread.
#[derive(Debug, Default)]
struct Shared {
    queue: Mutex<Vec<Record>>,
    closed: AtomicBool,
    /// Payload buffers handed back by the writer for reuse, so the loop
    /// does not allocate (and the writer does not free) one per message.
    free: Mutex<Vec<Vec<u8>>>,
    /// The run's start, ns since the Unix epoch (0: the simulated clock,
    /// whose records are stamped from 0).
    start_epoch_ns: AtomicU64,
}

/// The most spare buffers kept.
const POOL: usize = 4096;

/// How long the writer sleeps when there is nothing to write.
const POLL: std::time::Duration = std::time::Duration::from_millis(1);

/// MCAP chunks are written whole; a run killed with SIGKILL keeps every
/// chunk completed before (64 KiB: a few hundred cycles of a camera arm).
const CHUNK: u64 = 64 * 1024;

/// The name of the metadata record that says how the records are stamped
/// (written when the file is finished: a wall-clock run's start is known
/// at its first cycle).
pub const CLOCK_METADATA: &str = "trocar.clock";

/// `trocar.clock`: `clock` (`simulated` or `wall`), `start_epoch_ns` (what
/// was added to the run's clock in every record's log time; 0 on the
/// simulated clock) and, on the wall clock, `start_time` (UTC, RFC 3339).
fn clock_metadata(start_epoch_ns: u64) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    let wall = start_epoch_ns > 0;
    m.insert(
        "clock".to_string(),
        if wall { "wall" } else { "simulated" }.to_string(),
    );
    m.insert("start_epoch_ns".to_string(), start_epoch_ns.to_string());
    if wall {
        m.insert("start_time".to_string(), rfc3339(start_epoch_ns));
    }
    m
}

/// `ns` since the Unix epoch as RFC 3339 UTC with microseconds.
fn rfc3339(ns: u64) -> String {
    let t = time::OffsetDateTime::from_unix_timestamp_nanos(i128::from(ns))
        .unwrap_or(time::OffsetDateTime::UNIX_EPOCH);
    format!(
        "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:06}Z",
        t.year(),
        u8::from(t.month()),
        t.day(),
        t.hour(),
        t.minute(),
        t.second(),
        t.microsecond()
    )
}

fn write_loop(
    mut w: mcap::Writer<std::io::BufWriter<File>>,
    shared: &Shared,
    written: &AtomicU64,
    in_flight: &AtomicU64,
    mut frames: Vec<crate::frames::Frames>,
    topics: &[String],
    mut live: Option<crate::live::Live>,
) -> Result<u64, String> {
    let joint_topics: Vec<String> = frames
        .iter()
        .map(|f| format!("/{}/joint_states", f.name))
        .collect();
    let mut channels: BTreeMap<u32, u16> = BTreeMap::new();
    let mut schemas: BTreeMap<String, u16> = BTreeMap::new();
    let mut seq = 0u32;
    let err = |e: mcap::McapError| e.to_string();
    let mut batch = Vec::new();
    loop {
        crate::csv_writer::take_batch(&shared.queue, &mut batch, "log")?;
        if batch.is_empty() {
            if crate::csv_writer::drained(&shared.closed, &shared.queue) {
                break;
            }
            std::thread::sleep(POLL);
            continue;
        }
        let mut spent: Vec<Vec<u8>> = Vec::new();
        let n_batch = batch.len() as u64;
        in_flight.fetch_sub(n_batch, Ordering::Relaxed);
        // Set before the first record was queued (the queue's lock orders it).
        let epoch = shared.start_epoch_ns.load(Ordering::Relaxed);
        // The robots' frames and scene are derived here, off the control
        // loop, each right after its joint state: the file's order is the
        // loop's order whatever the batches were, so identical runs give
        // identical files.
        let mut records = Vec::with_capacity(batch.len() + 4);
        for mut r in batch.drain(..) {
            // A camera frame: written as Foxglove's image and calibration.
            if let Payload::Trocar(bytes) = &r.payload
                && bytes.get(2) == Some(&trocar_msg::Image::TYPE_ID)
            {
                let Some((schema, schema_json, image, calibration)) =
                    crate::foxglove_image::convert(bytes, epoch)
                else {
                    continue;
                };
                records.push(Record {
                    topic: CALIBRATION_TOPIC.saturating_sub(r.topic),
                    time_ns: r.time_ns,
                    payload: Payload::Json {
                        schema: "foxglove.CameraCalibration",
                        schema_json: trocar_scene::schemas::CAMERA_CALIBRATION,
                        text: calibration,
                    },
                });
                r.payload = Payload::Json {
                    schema,
                    schema_json,
                    text: image,
                };
                records.push(r);
                continue;
            }
            let derived = match &r.payload {
                Payload::Trocar(bytes) => frames
                    .iter_mut()
                    .find(|f| f.source == r.topic)
                    .map(|f| f.derive(bytes, epoch))
                    .unwrap_or_default(),
                Payload::Json { .. } => Vec::new(),
            };
            let time_ns = r.time_ns;
            records.push(r);
            records.extend(derived.into_iter().map(|d| Record {
                topic: derived_topic(d.topic),
                time_ns,
                payload: Payload::Json {
                    schema: d.schema,
                    schema_json: d.schema_json,
                    text: d.text,
                },
            }));
        }
        for r in records {
            let calibration_name: String;
            // The schema is only built for a channel's first message.
            let (text, schema): (String, Box<dyn Fn() -> (String, String)>) = match r.payload {
                Payload::Trocar(bytes) => {
                    let Ok((t, _)) = trocar_msg::peek(&bytes) else {
                        continue;
                    };
                    let mut text = String::with_capacity(256);
                    let ok = json::write_json(&bytes, &mut text).is_ok();
                    spent.push(bytes);
                    if !ok {
                        continue;
                    }
                    (
                        text,
                        Box::new(move || (json::schema_name(t), json::schema(t).to_string())),
                    )
                }
                Payload::Json {
                    schema,
                    schema_json,
                    text,
                } => (
                    text,
                    Box::new(move || (schema.to_string(), schema_json.to_string())),
                ),
            };
            let topic_name: &str = match r.topic {
                TF_TOPIC => "/tf",
                LOG_TOPIC => crate::foxglove_log::TOPIC,
                SCENE_TOPIC => "/scene",
                t if t <= JOINTS_TOPIC && t > JOINTS_TOPIC - 1024 => joint_topics
                    .get((JOINTS_TOPIC - t) as usize)
                    .map_or("unknown", |t| t),
                t if t <= CALIBRATION_TOPIC && t > CALIBRATION_TOPIC - 1024 => {
                    calibration_name = topics
                        .get((CALIBRATION_TOPIC - t) as usize)
                        .map_or_else(|| "unknown".to_string(), |k| format!("{k}/calibration"));
                    &calibration_name
                }
                t => topics.get(t as usize).map_or("unknown", |t| t),
            };
            let channel = match channels.get(&r.topic) {
                Some(c) => *c,
                None => {
                    let (schema_name, schema_text) = schema();
                    let schema = match schemas.get(&schema_name) {
                        Some(s) => *s,
                        None => {
                            let s = w
                                .add_schema(&schema_name, "jsonschema", schema_text.as_bytes())
                                .map_err(err)?;
                            schemas.insert(schema_name.clone(), s);
                            s
                        }
                    };
                    let c = w
                        .add_channel(schema, topic_name, "json", &BTreeMap::new())
                        .map_err(err)?;
                    channels.insert(r.topic, c);
                    c
                }
            };
            seq = seq.wrapping_add(1);
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: seq,
                log_time: r.time_ns.saturating_add(epoch),
                publish_time: r.time_ns.saturating_add(epoch),
            };
            w.write_to_known_channel(&header, text.as_bytes())
                .map_err(err)?;
            if let Some(l) = live.as_mut() {
                l.publish(topic_name, &*schema, text.as_bytes());
            }
            written.fetch_add(1, Ordering::Relaxed);
        }
        if let Ok(mut free) = shared.free.lock() {
            let room = POOL.saturating_sub(free.len());
            free.extend(spent.drain(..).take(room));
        }
    }
    w.write_metadata(&mcap::records::Metadata {
        name: CLOCK_METADATA.into(),
        metadata: clock_metadata(shared.start_epoch_ns.load(Ordering::Relaxed)),
    })
    .map_err(err)?;
    w.finish().map_err(err)?;
    Ok(written.load(Ordering::Relaxed))
}

impl McapSink {
    /// Opens `path`, writes the run's description (metadata and attachments:
    /// the workspace file and the robot models), and starts the thread.
    /// Opens `path` (see the module docs).
    ///
    /// # Errors
    /// When the file cannot be created or an attachment read.
    pub fn open(
        path: &Path,
        capacity: usize,
        metadata: BTreeMap<String, String>,
        attachments: &[PathBuf],
        views: Views,
        topics: Vec<String>,
        compression: Option<mcap::Compression>,
    ) -> Result<Self, String> {
        let Views { frames, live } = views;
        let file =
            File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let mut w = mcap::WriteOptions::new()
            .profile("trocar")
            .library(concat!(
                "trocar-plugin-sink-logger ",
                env!("CARGO_PKG_VERSION")
            ))
            .compression(compression)
            .chunk_size(Some(CHUNK))
            .create(std::io::BufWriter::with_capacity(256 * 1024, file))
            .map_err(|e| e.to_string())?;
        w.write_metadata(&mcap::records::Metadata {
            name: "trocar.run".into(),
            metadata,
        })
        .map_err(|e| e.to_string())?;
        for a in attachments {
            let data =
                std::fs::read(a).map_err(|e| format!("cannot attach {}: {e}", a.display()))?;
            let media = if a.extension().is_some_and(|e| e == "urdf" || e == "xml") {
                "application/xml"
            } else {
                "application/toml"
            };
            w.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: a.display().to_string(),
                media_type: media.into(),
                data: std::borrow::Cow::Owned(data),
            })
            .map_err(|e| e.to_string())?;
        }
        let shared = Arc::new(Shared::default());
        let written = Arc::new(AtomicU64::new(0));
        let in_flight = Arc::new(AtomicU64::new(0));
        let (s2, w2, f2) = (
            Arc::clone(&shared),
            Arc::clone(&written),
            Arc::clone(&in_flight),
        );
        let thread = std::thread::Builder::new()
            .name("trocar-mcap".into())
            .spawn(move || write_loop(w, &s2, &w2, &f2, frames, &topics, live))
            .map_err(|e| e.to_string())?;
        Ok(Self {
            shared,
            batch: Vec::new(),
            spare: Vec::new(),
            capacity: capacity.max(1),
            in_flight,
            wait_when_full: false,
            thread: Some(thread),
            dropped: 0,
            sent: 0,
            written,
            path: path.to_path_buf(),
        })
    }

    /// Stamps the records in epoch time: `ns` (the run's start, since the
    /// Unix epoch) is added to every record's time. Call it before the
    /// first [`McapSink::send`] (a wall-clock run, at its first cycle).
    pub fn set_start_epoch(&self, ns: u64) {
        self.shared.start_epoch_ns.store(ns, Ordering::Relaxed);
    }

    /// An empty buffer for a payload, reused from messages already written
    /// when there is one (no allocation in the loop once warm).
    pub fn buffer(&mut self) -> Vec<u8> {
        if self.spare.is_empty()
            && let Ok(mut free) = self.shared.free.lock()
        {
            std::mem::swap(&mut self.spare, &mut *free);
        }
        let mut b = self.spare.pop().unwrap_or_default();
        b.clear();
        b
    }

    /// Adds a message to this step's batch; when the writer is `capacity`
    /// messages behind, the message is dropped (counted): never blocks.
    pub fn send(&mut self, r: Record) {
        let behind = |s: &Self| s.in_flight.load(Ordering::Relaxed) as usize + s.batch.len();
        if behind(self) >= self.capacity {
            if !self.wait_when_full {
                self.dropped += 1;
                return;
            }
            // Simulated time: nothing real waits, so the loop waits for the
            // writer and the log stays complete.
            self.flush();
            while behind(self) >= self.capacity && !self.stopped() {
                std::thread::sleep(POLL);
            }
        }
        self.batch.push(r);
    }

    /// Whether the writer thread has stopped before being closed (it could
    /// not write: disk full, file too large…); [`McapSink::close`] says why.
    #[must_use]
    pub fn stopped(&self) -> bool {
        self.thread
            .as_ref()
            .is_some_and(std::thread::JoinHandle::is_finished)
    }

    /// Hands the step's batch to the writer thread: one wake-up per step.
    pub fn flush(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let n = self.batch.len() as u64;
        match self.shared.queue.lock() {
            Ok(mut q) => {
                self.in_flight.fetch_add(n, Ordering::Relaxed);
                q.append(&mut self.batch);
                self.sent += n;
            }
            Err(_) => {
                self.dropped += n;
                self.batch.clear();
            }
        }
    }

    /// Closes the queue, waits for the writer and finishes the file.
    ///
    /// # Errors
    /// The writer's error, if any.
    pub fn close(&mut self) -> Result<u64, String> {
        self.flush();
        self.shared.closed.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| "the MCAP writer thread panicked".to_string())?,
            None => Ok(self.written.load(Ordering::Relaxed)),
        }
    }
}
