//! Reading a recording: channels, counts, duration and gaps, from a complete file or from
//! one whose writer was killed.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::RecorderError;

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
    /// Metadata records by name (of a truncated file: those before the break).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// Reads the whole of `bytes` (the contents of `path`) record by record ([`crate::read`]).
/// A file that stops part-way is reported as truncated with every message before the
/// break.
pub fn inspect(path: &str, bytes: &[u8]) -> Result<Inspection, RecorderError> {
    let rec = crate::read(path, bytes)?;
    let gaps = rec.gaps();
    let mut channels: BTreeMap<String, ChannelSummary> = BTreeMap::new();
    for m in &rec.messages {
        let c = channels.entry(m.channel.topic.clone()).or_insert_with(|| {
            let (schema, schema_encoding) = m
                .channel
                .schema
                .as_ref()
                .map(|s| (s.name.clone(), s.encoding.clone()))
                .unwrap_or_default();
            ChannelSummary {
                topic: m.channel.topic.clone(),
                schema,
                schema_encoding,
                message_encoding: m.channel.message_encoding.clone(),
                gaps: gaps.get(&m.channel.topic).copied().unwrap_or(0),
                ..Default::default()
            }
        });
        c.messages += 1;
        c.bytes += m.data.len() as u64;
    }
    let start_ns = rec.messages.iter().map(|m| m.log_time).min().unwrap_or(0);
    let end_ns = rec.messages.iter().map(|m| m.log_time).max().unwrap_or(0);
    let channels: Vec<ChannelSummary> = channels.into_values().collect();
    Ok(Inspection {
        path: path.to_string(),
        size: bytes.len() as u64,
        messages: rec.messages.len() as u64,
        start_ns,
        end_ns,
        duration_s: (end_ns - start_ns) as f64 / 1e9,
        // The stats channel's own numbering is the recorder's, so it cannot have gaps
        // that the others do not; the total is over the recorded channels.
        gaps: channels.iter().map(|c| c.gaps).sum(),
        channels,
        truncated: rec.truncated,
        error: rec.error,
        metadata: rec.metadata,
    })
}
