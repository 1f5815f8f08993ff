//! The MCAP side of the logger: a writer thread behind a bounded queue, so
//! that writing never blocks the control loop. When the queue is full the
//! message is dropped and counted (the count is published and stored).

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use trocar_msg::json;

/// One message for the writer thread.
#[derive(Debug)]
pub(crate) struct Record {
    /// The port's key (the MCAP topic).
    pub(crate) topic: Arc<str>,
    /// Time on the run's clock, ns (log and publish time).
    pub(crate) time_ns: u64,
    /// The encoded trocar message.
    pub(crate) bytes: Vec<u8>,
}

/// The writer: a thread that owns the file.
#[derive(Debug)]
pub(crate) struct McapSink {
    tx: Option<SyncSender<Record>>,
    thread: Option<JoinHandle<Result<u64, String>>>,
    pub(crate) dropped: u64,
    pub(crate) sent: u64,
    pub(crate) written: Arc<AtomicU64>,
    pub(crate) path: PathBuf,
}

/// MCAP chunks are written whole; a run killed with SIGKILL keeps every
/// chunk completed before (64 KiB: a few hundred cycles of a camera arm).
const CHUNK: u64 = 64 * 1024;

fn write_loop(
    mut w: mcap::Writer<File>,
    rx: &Receiver<Record>,
    written: &AtomicU64,
) -> Result<u64, String> {
    let mut channels: BTreeMap<Arc<str>, u16> = BTreeMap::new();
    let mut schemas: BTreeMap<u8, u16> = BTreeMap::new();
    let mut seq = 0u32;
    let err = |e: mcap::McapError| e.to_string();
    for r in rx {
        let Ok((t, _)) = trocar_msg::peek(&r.bytes) else {
            continue;
        };
        let Ok(value) = json::to_json(&r.bytes) else {
            continue;
        };
        let channel = match channels.get(&r.topic) {
            Some(c) => *c,
            None => {
                let schema = match schemas.get(&t) {
                    Some(s) => *s,
                    None => {
                        let s = w
                            .add_schema(
                                &json::schema_name(t),
                                "jsonschema",
                                json::schema(t).to_string().as_bytes(),
                            )
                            .map_err(err)?;
                        schemas.insert(t, s);
                        s
                    }
                };
                let c = w
                    .add_channel(schema, &r.topic, "json", &BTreeMap::new())
                    .map_err(err)?;
                channels.insert(r.topic.clone(), c);
                c
            }
        };
        seq = seq.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq,
            log_time: r.time_ns,
            publish_time: r.time_ns,
        };
        w.write_to_known_channel(&header, value.to_string().as_bytes())
            .map_err(err)?;
        written.fetch_add(1, Ordering::Relaxed);
    }
    w.finish().map_err(err)?;
    Ok(written.load(Ordering::Relaxed))
}

impl McapSink {
    /// Opens `path`, writes the run's description (metadata and attachments:
    /// the workspace file and the robot models), and starts the thread.
    pub(crate) fn open(
        path: &Path,
        capacity: usize,
        metadata: BTreeMap<String, String>,
        attachments: &[PathBuf],
    ) -> Result<Self, String> {
        let file =
            File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let mut w = mcap::WriteOptions::new()
            .profile("trocar")
            .library(concat!(
                "trocar-plugin-sink-logger ",
                env!("CARGO_PKG_VERSION")
            ))
            .compression(None)
            .chunk_size(Some(CHUNK))
            .create(file)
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
        let (tx, rx) = sync_channel::<Record>(capacity.max(1));
        let written = Arc::new(AtomicU64::new(0));
        let w2 = Arc::clone(&written);
        let thread = std::thread::Builder::new()
            .name("trocar-mcap".into())
            .spawn(move || write_loop(w, &rx, &w2))
            .map_err(|e| e.to_string())?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            dropped: 0,
            sent: 0,
            written,
            path: path.to_path_buf(),
        })
    }

    /// Queues a message; a full queue drops it (counted), never blocks.
    pub(crate) fn send(&mut self, r: Record) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(r) {
            Ok(()) => self.sent += 1,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    /// Closes the queue, waits for the writer and finishes the file.
    pub(crate) fn close(&mut self) -> Result<u64, String> {
        drop(self.tx.take());
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| "the MCAP writer thread panicked".to_string())?,
            None => Ok(self.written.load(Ordering::Relaxed)),
        }
    }
}
