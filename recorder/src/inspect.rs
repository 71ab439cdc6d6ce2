//! Reading a recording: channels, counts, duration and gaps, from a complete file or from
//! one whose writer was killed.

use std::collections::BTreeMap;

use mcap::MessageStream;
use serde::Serialize;

use crate::{probe, GapCounter, RecorderError};

/// One channel of a recording.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ChannelSummary {
    /// Key expression.
    pub topic: String,
    /// Schema name (empty if the channel has none).
    pub schema: String,
    /// Schema encoding, e.g. `jsonschema`.
    pub schema_encoding: String,
    /// Message encoding, e.g. `json`.
    pub message_encoding: String,
    /// Messages read.
    pub messages: u64,
    /// Payload bytes read.
    pub bytes: u64,
    /// Messages missing by header sequence number.
    pub gaps: u64,
}

/// What a recording holds.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Inspection {
    /// The file.
    pub path: String,
    /// Size in bytes.
    pub size: u64,
    /// Channels, in topic order.
    pub channels: Vec<ChannelSummary>,
    /// Messages read.
    pub messages: u64,
    /// First log time, ns.
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
    /// `end - start` in seconds.
    pub duration_s: f64,
    /// Total sequence gaps over all channels.
    pub gaps: u64,
    /// The file ends before its footer (the writer did not finish).
    pub truncated: bool,
    /// Why reading stopped early, if it did.
    pub error: Option<String>,
    /// Metadata records by name (complete files only).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// Reads the whole of `bytes` (the contents of `path`) message by message. A file that
/// stops part-way is reported as truncated with every message before the break.
pub fn inspect(path: &str, bytes: &[u8]) -> Result<Inspection, RecorderError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecorderError::NotMcap {
            path: path.to_string(),
            reason: "it does not start with the MCAP magic".into(),
        });
    }
    let mut out = Inspection {
        path: path.to_string(),
        size: bytes.len() as u64,
        ..Default::default()
    };
    let mut channels: BTreeMap<String, (ChannelSummary, GapCounter)> = BTreeMap::new();
    let stream = MessageStream::new(bytes)?;
    let mut first = true;
    for msg in stream {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                out.error = Some(e.to_string());
                break;
            }
        };
        let entry = channels
            .entry(msg.channel.topic.clone())
            .or_insert_with(|| {
                let (schema, schema_encoding) = msg
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.encoding.clone()))
                    .unwrap_or_default();
                (
                    ChannelSummary {
                        topic: msg.channel.topic.clone(),
                        schema,
                        schema_encoding,
                        message_encoding: msg.channel.message_encoding.clone(),
                        ..Default::default()
                    },
                    GapCounter::default(),
                )
            });
        entry.0.messages += 1;
        entry.0.bytes += msg.data.len() as u64;
        if let Some(h) = probe(&msg.data) {
            entry.1.observe(&h.source, h.seq);
        }
        out.messages += 1;
        if first {
            out.start_ns = msg.log_time;
            out.end_ns = msg.log_time;
            first = false;
        }
        out.start_ns = out.start_ns.min(msg.log_time);
        out.end_ns = out.end_ns.max(msg.log_time);
    }
    out.truncated = mcap::read::footer(bytes).is_err() || !bytes.ends_with(mcap::MAGIC);
    if !out.truncated {
        if let Ok(Some(summary)) = mcap::Summary::read(bytes) {
            for index in &summary.metadata_indexes {
                if let Ok(m) = mcap::read::metadata(bytes, index) {
                    out.metadata.insert(m.name, m.metadata);
                }
            }
        }
    }
    out.channels = channels
        .into_values()
        .map(|(mut c, g)| {
            c.gaps = g.gaps();
            c
        })
        .collect();
    // The stats channel's own numbering is the recorder's, so it cannot have gaps that the
    // others do not; the total is over the recorded channels.
    out.gaps = out.channels.iter().map(|c| c.gaps).sum();
    out.duration_s = (out.end_ns - out.start_ns) as f64 / 1e9;
    Ok(out)
}
