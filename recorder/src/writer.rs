//! The MCAP writer of the recorder: one channel per key, schemas attached, zstd chunks
//! flushed on a timer, gap counts kept per channel.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use sayzen_schemas::{encode, keys, ChannelStats, Header, RecorderStatus};

use crate::{probe, GapCounter, RecorderError, INFO_METADATA, STATS_METADATA, UNKNOWN_SCHEMA};

/// Settings of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct RecorderConfig {
    /// A message older than this (ns) is on disk: a killed recorder loses at most the
    /// messages of the last flush interval. The open chunk is flushed once its oldest
    /// message has waited half of it, which leaves the other half for the caller's
    /// polling and scheduling.
    pub flush_interval_ns: u64,
    /// Chunk size at which a chunk is closed anyway, bytes.
    pub chunk_size: u64,
    /// zstd (true) or no compression.
    pub zstd: bool,
    /// Robot the recording is of; its prefix is stripped to find each key's schema.
    pub robot: String,
    /// Write a stats message on `recorder/stats` at every flush.
    pub stats_channel: bool,
    /// Free-form facts to store as file metadata (build version, configuration, …).
    pub info: BTreeMap<String, String>,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            flush_interval_ns: 1_000_000_000,
            chunk_size: 4 * 1024 * 1024,
            zstd: true,
            robot: keys::DEFAULT_ROBOT.to_string(),
            stats_channel: true,
            info: BTreeMap::new(),
        }
    }
}

#[derive(Debug)]
struct Channel {
    id: u16,
    schema: String,
    /// Payloads on this channel should carry a sayzen header.
    expects_header: bool,
    messages: u64,
    bytes: u64,
    next_sequence: u32,
    gaps: GapCounter,
}

/// Writes bus traffic to one MCAP file.
pub struct Recorder<W: Write + Seek> {
    cfg: RecorderConfig,
    path: String,
    writer: Writer<W>,
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<String, Channel>,
    stats_key: String,
    stats_seq: u64,
    /// Receive time of the oldest message not yet flushed.
    oldest_unflushed_ns: Option<u64>,
    unflushed: u64,
    malformed: u64,
}

impl Recorder<BufWriter<File>> {
    /// Creates the file at `path` (its folder is created too) and starts recording.
    pub fn create(path: &str, cfg: RecorderConfig) -> Result<Self, RecorderError> {
        let io = |source| RecorderError::Io {
            path: path.to_string(),
            source,
        };
        if let Some(dir) = std::path::Path::new(path).parent() {
            if !dir.as_os_str().is_empty() {
                std::fs::create_dir_all(dir).map_err(io)?;
            }
        }
        let file = File::create(path).map_err(io)?;
        Recorder::new(BufWriter::with_capacity(1 << 20, file), path, cfg)
    }
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts recording into `w`; `path` is what status reports call it.
    pub fn new(w: W, path: &str, cfg: RecorderConfig) -> Result<Self, RecorderError> {
        let opts = WriteOptions::new()
            .compression(cfg.zstd.then_some(Compression::Zstd))
            .chunk_size(Some(cfg.chunk_size))
            .profile("")
            .library(concat!("sayzen-recorder ", env!("CARGO_PKG_VERSION")));
        let mut writer = Writer::with_options(w, opts)?;
        if !cfg.info.is_empty() {
            writer.write_metadata(&Metadata {
                name: INFO_METADATA.to_string(),
                metadata: cfg.info.clone(),
            })?;
        }
        let stats_key = sayzen_schemas::Keys::new(&cfg.robot)?.recorder_stats();
        Ok(Recorder {
            cfg,
            path: path.to_string(),
            writer,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            stats_key,
            stats_seq: 0,
            oldest_unflushed_ns: None,
            unflushed: 0,
            malformed: 0,
        })
    }

    fn channel(&mut self, key: &str) -> Result<&mut Channel, RecorderError> {
        if !self.channels.contains_key(key) {
            if self.channels.len() >= u16::MAX as usize - 1 {
                return Err(RecorderError::TooManyChannels);
            }
            let schema = crate::schema_name(&self.cfg.robot, key);
            let schema_id = match self.schemas.get(schema) {
                Some(id) => *id,
                None => {
                    let text = crate::schema_text(schema);
                    let id = self
                        .writer
                        .add_schema(schema, "jsonschema", text.as_bytes())?;
                    self.schemas.insert(schema.to_string(), id);
                    id
                }
            };
            let id = self
                .writer
                .add_channel(schema_id, key, "json", &BTreeMap::new())?;
            self.channels.insert(
                key.to_string(),
                Channel {
                    id,
                    schema: schema.to_string(),
                    expects_header: schema.starts_with("sayzen.") && schema != UNKNOWN_SCHEMA,
                    messages: 0,
                    bytes: 0,
                    next_sequence: 0,
                    gaps: GapCounter::default(),
                },
            );
        }
        // Inserted just above when missing.
        self.channels
            .get_mut(key)
            .ok_or(RecorderError::TooManyChannels)
    }

    /// Records one message that arrived on `key` at `receive_ns`, then flushes if the flush
    /// interval has passed. A payload without a readable header is still recorded (and
    /// counted as malformed when its key expects a sayzen header).
    pub fn record(
        &mut self,
        key: &str,
        payload: &[u8],
        receive_ns: u64,
    ) -> Result<(), RecorderError> {
        let header = probe(payload);
        let ch = self.channel(key)?;
        let malformed = header.is_none() && ch.expects_header;
        let publish_time = match &header {
            Some(h) => {
                ch.gaps.observe(&h.source, h.seq);
                if h.stamp_ns > 0 {
                    h.stamp_ns
                } else {
                    receive_ns
                }
            }
            None => receive_ns,
        };
        let msg = MessageHeader {
            channel_id: ch.id,
            sequence: ch.next_sequence,
            log_time: receive_ns,
            publish_time,
        };
        ch.next_sequence = ch.next_sequence.wrapping_add(1);
        ch.messages += 1;
        ch.bytes += payload.len() as u64;
        self.writer.write_to_known_channel(&msg, payload)?;
        if malformed {
            self.malformed += 1;
        }
        self.unflushed += 1;
        self.oldest_unflushed_ns.get_or_insert(receive_ns);
        self.poll(receive_ns)
    }

    /// Flushes the open chunk once its oldest message has waited half the flush
    /// interval. Call this on a timer too (every tenth of the interval or so), so that a
    /// quiet bus still gets its last messages to disk.
    pub fn poll(&mut self, now_ns: u64) -> Result<(), RecorderError> {
        if let Some(oldest) = self.oldest_unflushed_ns {
            if now_ns.saturating_sub(oldest) >= self.cfg.flush_interval_ns / 2 {
                self.flush(now_ns)?;
            }
        }
        Ok(())
    }

    /// How often a caller should call [`Recorder::poll`].
    pub fn poll_interval(&self) -> std::time::Duration {
        std::time::Duration::from_nanos((self.cfg.flush_interval_ns / 10).max(1_000_000))
    }

    /// Writes a stats message and closes the open chunk, pushing it to the OS.
    pub fn flush(&mut self, now_ns: u64) -> Result<(), RecorderError> {
        self.oldest_unflushed_ns = None;
        if self.unflushed == 0 {
            return Ok(());
        }
        if self.cfg.stats_channel {
            let mut status = self.status();
            status.header.seq = self.stats_seq;
            status.header.stamp_ns = now_ns;
            self.stats_seq += 1;
            let bytes = encode(&status);
            let key = self.stats_key.clone();
            let ch = self.channel(&key)?;
            let msg = MessageHeader {
                channel_id: ch.id,
                sequence: ch.next_sequence,
                log_time: now_ns,
                publish_time: now_ns,
            };
            ch.next_sequence = ch.next_sequence.wrapping_add(1);
            ch.messages += 1;
            ch.bytes += bytes.len() as u64;
            self.writer.write_to_known_channel(&msg, &bytes)?;
        }
        self.writer.flush()?;
        self.unflushed = 0;
        Ok(())
    }

    /// Counters of every channel.
    pub fn status(&self) -> RecorderStatus {
        RecorderStatus {
            header: Header::new("recorder"),
            path: self.path.clone(),
            channels: self
                .channels
                .iter()
                .map(|(topic, c)| ChannelStats {
                    topic: topic.clone(),
                    schema: c.schema.clone(),
                    messages: c.messages,
                    bytes: c.bytes,
                    gaps: c.gaps.gaps(),
                })
                .collect(),
            malformed: self.malformed,
        }
    }

    /// Writes the closing statistics as metadata, the summary and the footer.
    pub fn finish(mut self, now_ns: u64) -> Result<RecorderStatus, RecorderError> {
        self.flush(now_ns)?;
        let status = self.status();
        let mut meta = BTreeMap::new();
        for c in &status.channels {
            meta.insert(
                c.topic.clone(),
                format!("messages={} bytes={} gaps={}", c.messages, c.bytes, c.gaps),
            );
        }
        meta.insert("malformed".into(), status.malformed.to_string());
        meta.insert(
            "total_gaps".into(),
            status
                .channels
                .iter()
                .map(|c| c.gaps)
                .sum::<u64>()
                .to_string(),
        );
        self.writer.write_metadata(&Metadata {
            name: STATS_METADATA.to_string(),
            metadata: meta,
        })?;
        self.writer.finish()?;
        self.writer
            .into_inner()
            .flush()
            .map_err(|source| RecorderError::Io {
                path: self.path.clone(),
                source,
            })?;
        Ok(status)
    }
}
