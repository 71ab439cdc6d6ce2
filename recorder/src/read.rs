//! Reading every record of a recording in file order, from a complete file or from one
//! whose writer was killed (everything up to the first damaged record).

use std::collections::BTreeMap;
use std::sync::Arc;

use mcap::records::Record;

use crate::{probe, GapCounter, RecorderError};

/// A schema of a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SchemaRecord {
    /// Name, e.g. `sayzen.Observation`.
    pub name: String,
    /// Encoding, e.g. `jsonschema`.
    pub encoding: String,
    /// The schema itself.
    pub data: Vec<u8>,
}

/// A channel of a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelRecord {
    /// Key expression.
    pub topic: String,
    /// Message encoding, e.g. `json`.
    pub message_encoding: String,
    /// Its schema, if any.
    pub schema: Option<Arc<SchemaRecord>>,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
}

/// One recorded message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordedMessage {
    /// Its channel.
    pub channel: Arc<ChannelRecord>,
    /// The recorder's per-channel sequence number.
    pub sequence: u32,
    /// When the recorder received it, ns since the Unix epoch.
    pub log_time: u64,
    /// When its sender stamped it.
    pub publish_time: u64,
    /// The payload, as it was on the bus.
    pub data: Vec<u8>,
}

/// An attachment of a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AttachmentRecord {
    /// Name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Log time.
    pub log_time: u64,
    /// Contents.
    pub data: Vec<u8>,
}

/// Everything readable in a recording.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Messages in file order.
    pub messages: Vec<RecordedMessage>,
    /// Metadata records by name, in file order (a later record of a name replaces an
    /// earlier one).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments in file order.
    pub attachments: Vec<AttachmentRecord>,
    /// The file stops before its footer.
    pub truncated: bool,
    /// Why reading stopped early, if it did.
    pub error: Option<String>,
}

impl Recording {
    /// Messages lost before the recorder, by header sequence number, per topic (every
    /// topic whose messages carry a sayzen header; 0 where none were lost).
    pub fn gaps(&self) -> BTreeMap<String, u64> {
        let mut gaps: BTreeMap<String, GapCounter> = BTreeMap::new();
        for m in &self.messages {
            if let Some(h) = probe(&m.data) {
                gaps.entry(m.channel.topic.clone())
                    .or_default()
                    .observe(&h.source, h.seq);
            }
        }
        gaps.into_iter().map(|(t, g)| (t, g.gaps())).collect()
    }

    /// The robots its topics are under (`sayzen/<robot>/…`), each once, sorted.
    pub fn robots(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for m in &self.messages {
            let mut parts = m.channel.topic.split('/');
            if let (Some(sayzen_schemas::keys::ROOT), Some(robot)) = (parts.next(), parts.next()) {
                if !out.iter().any(|r| r == robot) {
                    out.push(robot.to_string());
                }
            }
        }
        out.sort();
        out
    }

    /// The messages in log-time order, ties kept in file order.
    pub fn by_log_time(&self) -> Vec<&RecordedMessage> {
        let mut v: Vec<&RecordedMessage> = self.messages.iter().collect();
        v.sort_by_key(|m| m.log_time);
        v
    }
}

/// Reads every record of `bytes` (the contents of `path`) in file order. A file that
/// stops part-way gives every message before the break and says why it stopped.
pub fn read(path: &str, bytes: &[u8]) -> Result<Recording, RecorderError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecorderError::NotMcap {
            path: path.to_string(),
            reason: "it does not start with the MCAP magic".into(),
        });
    }
    let mut out = Recording {
        truncated: mcap::read::footer(bytes).is_err() || !bytes.ends_with(mcap::MAGIC),
        ..Default::default()
    };
    let mut schemas: BTreeMap<u16, Arc<SchemaRecord>> = BTreeMap::new();
    let mut channels: BTreeMap<u16, Arc<ChannelRecord>> = BTreeMap::new();
    let mut ended = false;
    for record in mcap::read::ChunkFlattener::new(bytes)? {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                out.error = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Schema { header, data } => {
                schemas.entry(header.id).or_insert_with(|| {
                    Arc::new(SchemaRecord {
                        name: header.name,
                        encoding: header.encoding,
                        data: data.into_owned(),
                    })
                });
            }
            Record::Channel(c) if channels.contains_key(&c.id) => {}
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).cloned();
                if schema.is_none() && c.schema_id != 0 {
                    out.error = Some(format!(
                        "channel {} names schema {}, which was not defined before it",
                        c.topic, c.schema_id
                    ));
                    break;
                }
                channels.insert(
                    c.id,
                    Arc::new(ChannelRecord {
                        topic: c.topic,
                        message_encoding: c.message_encoding,
                        schema,
                        metadata: c.metadata,
                    }),
                );
            }
            Record::Message { header, data } => {
                let Some(channel) = channels.get(&header.channel_id) else {
                    out.error = Some(format!(
                        "a message on channel {}, which was not defined before it",
                        header.channel_id
                    ));
                    break;
                };
                out.messages.push(RecordedMessage {
                    channel: channel.clone(),
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) => {
                out.metadata.insert(m.name, m.metadata);
            }
            Record::Attachment { header, data, .. } => out.attachments.push(AttachmentRecord {
                name: header.name,
                media_type: header.media_type,
                log_time: header.log_time,
                data: data.into_owned(),
            }),
            // The data section ends here; the summary repeats what came before.
            Record::DataEnd(_) => {
                ended = true;
                break;
            }
            _ => {}
        }
    }
    if !ended && out.error.is_none() && out.truncated {
        out.error = Some("the file ends before its data section does".into());
    }
    Ok(out)
}
