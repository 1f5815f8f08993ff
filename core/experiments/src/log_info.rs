//! `trocar info RUN.mcap`: what a log holds, without reading its messages
//! when it has a summary (as `ros2 bag info` and `mcap info` do) — the run
//! it describes, its clock and duration, and per channel the schema, the
//! message count and the mean rate; a file without a summary (a killed
//! run) is read through once instead, and says so.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::report::ReportError;

/// One channel of a log.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ChannelInfo {
    /// The topic.
    pub topic: String,
    /// Its schema's name (`trocar.JointState`, `foxglove.FrameTransforms`…).
    pub schema: String,
    /// The message encoding (`json`).
    pub encoding: String,
    /// How many messages.
    pub messages: u64,
    /// Messages per second over the log's duration.
    pub rate_hz: f64,
}

/// An attachment of a log.
#[derive(Debug, Clone, Serialize, PartialEq, Eq)]
pub struct AttachmentInfo {
    /// Its name (the file's path when logged).
    pub name: String,
    /// Its size, bytes.
    pub bytes: u64,
}

/// What a log holds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LogInfo {
    /// The file.
    pub file: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Whether the summary was read (else the file was read through).
    pub summary: bool,
    /// The MCAP profile (`trocar` for trocar's logs).
    pub profile: String,
    /// The metadata records by name (`trocar.run`: workspace, version;
    /// `trocar.clock`: the clock and the start time).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// First to last message, s.
    pub duration_s: f64,
    /// Messages in all.
    pub messages: u64,
    /// Chunks, and their compression (`zstd`, or "" for none).
    pub chunks: u64,
    /// The chunks' compression(s).
    pub compression: Vec<String>,
    /// Uncompressed over compressed size of the chunks (1 without chunks).
    pub compression_ratio: f64,
    /// The channels, by topic.
    pub channels: Vec<ChannelInfo>,
    /// The attachments.
    pub attachments: Vec<AttachmentInfo>,
}

/// Reads what `path` holds.
///
/// # Errors
/// [`ReportError::Io`] when it cannot be read, [`ReportError::NotMcap`]
/// when it is not MCAP or damaged before its first message.
pub fn log_info(path: &Path) -> Result<LogInfo, ReportError> {
    let bytes = crate::report::read_bytes(path)?;
    let not_mcap = |m: String| ReportError::not_mcap(path, m);
    let mut info = LogInfo {
        file: path.to_path_buf(),
        bytes: bytes.len() as u64,
        summary: false,
        profile: String::new(),
        metadata: BTreeMap::new(),
        duration_s: 0.0,
        messages: 0,
        chunks: 0,
        compression: Vec::new(),
        compression_ratio: 1.0,
        channels: Vec::new(),
        attachments: Vec::new(),
    };
    // (topic, schema, encoding) and count per channel id; first and last time.
    let mut channels = Channels::new();
    let mut span = (u64::MAX, 0u64);
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(not_mcap("no MCAP magic at its start".into()));
    }
    // A killed run's file has no summary (nor footer): it is read through.
    let summary = mcap::Summary::read(&bytes).ok().flatten();
    let (mut packed, mut unpacked) = (0u64, 0u64);
    if let Some(s) = summary.as_ref().filter(|s| s.stats.is_some()) {
        info.summary = true;
        let stats = s.stats.clone().unwrap_or_default();
        for (id, c) in &s.channels {
            let schema = c
                .schema
                .as_ref()
                .map_or_else(String::new, |s| s.name.clone());
            let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
            channels.insert(
                *id,
                (c.topic.clone(), schema, c.message_encoding.clone(), n),
            );
        }
        info.messages = stats.message_count;
        if stats.message_count > 0 {
            span = (stats.message_start_time, stats.message_end_time);
        }
        for c in &s.chunk_indexes {
            info.chunks += 1;
            packed += c.compressed_size;
            unpacked += c.uncompressed_size;
            if !info.compression.contains(&c.compression) {
                info.compression.push(c.compression.clone());
            }
        }
        for a in &s.attachment_indexes {
            info.attachments.push(AttachmentInfo {
                name: a.name.clone(),
                bytes: a.data_size,
            });
        }
        for m in &s.metadata_indexes {
            let m = mcap::read::metadata(&bytes, m).map_err(|e| not_mcap(e.to_string()))?;
            info.metadata.insert(m.name, m.metadata);
        }
        // The header (the profile) is the file's first record.
        if let Some(Ok(mcap::records::Record::Header(h))) = mcap::read::LinearReader::new(&bytes)
            .ok()
            .and_then(|mut r| r.next())
        {
            info.profile = h.profile;
        }
    } else {
        // No summary: every record, in order, up to a damaged tail.
        let options = mcap::read::Options::IgnoreEndMagic.into();
        let reader = mcap::read::LinearReader::new_with_options(&bytes, options)
            .map_err(|e| not_mcap(e.to_string()))?;
        let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
        for r in reader {
            let Ok(r) = r else { break };
            if let mcap::records::Record::Chunk { header, data } = r {
                info.chunks += 1;
                packed += header.compressed_size;
                unpacked += header.uncompressed_size;
                if !info.compression.contains(&header.compression) {
                    info.compression.push(header.compression.clone());
                }
                let Ok(records) = mcap::read::ChunkReader::new(header, &data) else {
                    break;
                };
                for r in records {
                    let Ok(r) = r else { break };
                    tally(r, &mut info, &mut schemas, &mut channels, &mut span);
                }
            } else {
                tally(r, &mut info, &mut schemas, &mut channels, &mut span);
            }
        }
    }
    #[allow(clippy::cast_precision_loss, reason = "durations and counts")]
    {
        if info.messages > 0 {
            info.duration_s = span.1.saturating_sub(span.0) as f64 * 1e-9;
        }
        if packed > 0 {
            info.compression_ratio = unpacked as f64 / packed as f64;
        }
        let d = info.duration_s;
        info.channels = channels
            .into_values()
            .map(|(topic, schema, encoding, messages)| ChannelInfo {
                rate_hz: if d > 0.0 { messages as f64 / d } else { 0.0 },
                topic,
                schema,
                encoding,
                messages,
            })
            .collect();
    }
    info.channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    Ok(info)
}

/// Channels by id: topic, schema, encoding, message count.
type Channels = BTreeMap<u16, (String, String, String, u64)>;

/// Counts one record of a log read through.
fn tally(
    r: mcap::records::Record<'_>,
    info: &mut LogInfo,
    schemas: &mut BTreeMap<u16, String>,
    channels: &mut Channels,
    span: &mut (u64, u64),
) {
    match r {
        mcap::records::Record::Header(h) => info.profile = h.profile,
        mcap::records::Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name);
        }
        mcap::records::Record::Channel(c) => {
            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
            channels.insert(c.id, (c.topic, schema, c.message_encoding, 0));
        }
        mcap::records::Record::Metadata(m) => {
            info.metadata.insert(m.name, m.metadata);
        }
        mcap::records::Record::Attachment { header, data, .. } => {
            info.attachments.push(AttachmentInfo {
                name: header.name,
                bytes: data.len() as u64,
            });
        }
        mcap::records::Record::Message { header, .. } => {
            info.messages += 1;
            span.0 = span.0.min(header.log_time);
            span.1 = span.1.max(header.log_time);
            if let Some(c) = channels.get_mut(&header.channel_id) {
                c.3 += 1;
            }
        }
        _ => {}
    }
}
