//! `sayzen recover`: a clean, indexed MCAP file from a damaged one, holding every
//! message, schema, channel, metadata record and attachment that could be read.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::sync::Arc;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use serde::Serialize;

use crate::read::{ChannelRecord, Recording};
use crate::RecorderError;

/// Metadata record name a recovered file carries: where it came from.
pub const RECOVERY_METADATA: &str = "sayzen.recovery";

/// What a recovery wrote.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Recovered {
    /// Messages written.
    pub messages: u64,
    /// Channels written.
    pub channels: usize,
    /// The input stopped before its footer.
    pub truncated: bool,
    /// Why reading the input stopped, if it did.
    pub error: Option<String>,
    /// Last log time recovered, ns.
    pub end_ns: u64,
}

/// Writes `rec` (read from `source`) into `w` as a complete MCAP file.
pub fn recover<W: Write + Seek>(
    rec: &Recording,
    source: &str,
    w: W,
) -> Result<Recovered, RecorderError> {
    let opts = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .profile("")
        .library(concat!(
            "sayzen-recorder ",
            env!("CARGO_PKG_VERSION"),
            " (recover)"
        ));
    let mut writer = Writer::with_options(w, opts)?;
    let mut schema_ids: BTreeMap<(String, String, Vec<u8>), u16> = BTreeMap::new();
    let mut channel_ids: BTreeMap<*const ChannelRecord, u16> = BTreeMap::new();
    let mut out = Recovered {
        truncated: rec.truncated,
        error: rec.error.clone(),
        ..Default::default()
    };
    for m in &rec.messages {
        let key = Arc::as_ptr(&m.channel);
        let id = match channel_ids.get(&key) {
            Some(id) => *id,
            None => {
                let schema_id = match &m.channel.schema {
                    None => 0,
                    Some(s) => {
                        let k = (s.name.clone(), s.encoding.clone(), s.data.clone());
                        match schema_ids.get(&k) {
                            Some(id) => *id,
                            None => {
                                let id = writer.add_schema(&s.name, &s.encoding, &s.data)?;
                                schema_ids.insert(k, id);
                                id
                            }
                        }
                    }
                };
                let id = writer.add_channel(
                    schema_id,
                    &m.channel.topic,
                    &m.channel.message_encoding,
                    &m.channel.metadata,
                )?;
                channel_ids.insert(key, id);
                id
            }
        };
        writer.write_to_known_channel(
            &MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &m.data,
        )?;
        out.messages += 1;
        out.end_ns = out.end_ns.max(m.log_time);
    }
    for a in &rec.attachments {
        writer.attach(&Attachment {
            log_time: a.log_time,
            create_time: a.log_time,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            data: std::borrow::Cow::Borrowed(&a.data),
        })?;
    }
    for (name, metadata) in &rec.metadata {
        writer.write_metadata(&Metadata {
            name: name.clone(),
            metadata: metadata.clone(),
        })?;
    }
    let mut info = BTreeMap::new();
    info.insert("source".to_string(), source.to_string());
    info.insert("messages".to_string(), out.messages.to_string());
    info.insert("truncated".to_string(), rec.truncated.to_string());
    if let Some(e) = &rec.error {
        info.insert("stopped_at".to_string(), e.clone());
    }
    writer.write_metadata(&Metadata {
        name: RECOVERY_METADATA.to_string(),
        metadata: info,
    })?;
    writer.finish()?;
    out.channels = channel_ids.len();
    Ok(out)
}
