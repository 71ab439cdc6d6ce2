//! Recording the sayzen bus to MCAP, and reading recordings back.
//!
//! [`Recorder`] is sans-io in spirit: it is fed `(key, payload, receive time)` and the
//! current time, and writes one MCAP channel per key with the key's JSON Schema, zstd
//! chunks, a chunk flushed at least every flush interval (so a killed recorder leaves a
//! readable file), and per-channel sequence-gap counts in a stats channel and in the
//! file's metadata. [`inspect`] reads a file, complete or truncated.

pub mod foxglove;
mod gaps;
mod inspect;
mod probe;
mod read;
mod recover;
pub mod replay;
mod writer;

pub use gaps::GapCounter;
pub use inspect::{inspect, ChannelSummary, Inspection};
pub use probe::{probe, Probe};
pub use read::{read, AttachmentRecord, ChannelRecord, RecordedMessage, Recording, SchemaRecord};
pub use recover::{recover, Recovered, RECOVERY_METADATA};
pub use writer::{Recorder, RecorderConfig};

/// What can go wrong recording or reading.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The file could not be created, written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP library refused a write or a read.
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    /// The file is not MCAP at all.
    #[error("{path} is not an MCAP file: {reason}")]
    NotMcap {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// Too many channels (MCAP ids are 16-bit).
    #[error("too many channels")]
    TooManyChannels,
    /// A robot name that cannot be a key chunk.
    #[error("robot name: {0}")]
    Robot(#[from] sayzen_schemas::keys::KeyError),
}

/// Metadata record name of the recorder's closing statistics.
pub const STATS_METADATA: &str = "sayzen.stats";
/// Metadata record name of what produced the file.
pub const INFO_METADATA: &str = "sayzen.info";
/// Schema name written for keys that have no sayzen schema.
pub const UNKNOWN_SCHEMA: &str = "sayzen.Unknown";

/// The schema name of bus key `key` of robot `robot` ([`UNKNOWN_SCHEMA`] for a key
/// without one), as the recorder's channels and the Foxglove server advertise it.
pub fn schema_name(robot: &str, key: &str) -> &'static str {
    let prefix = format!("{}/{robot}/", sayzen_schemas::keys::ROOT);
    key.strip_prefix(prefix.as_str())
        .and_then(sayzen_schemas::keys::schema_of)
        .unwrap_or(UNKNOWN_SCHEMA)
}

/// The JSON Schema text of schema `name` (an open object for [`UNKNOWN_SCHEMA`]).
pub fn schema_text(name: &str) -> String {
    sayzen_schemas::schema_text(name)
        .unwrap_or_else(|| format!(r#"{{"title":"{UNKNOWN_SCHEMA}","type":"object"}}"#))
}

#[cfg(test)]
mod tests;
