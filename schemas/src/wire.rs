//! Encoding and decoding of payloads, with errors that name the key and the problem.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::Header;

/// A sayzen message type: a stable schema name and access to its header.
pub trait Message: Serialize + DeserializeOwned + schemars::JsonSchema {
    /// Stable schema name, e.g. `sayzen.Observation`.
    const NAME: &'static str;
    /// The message's header.
    fn header(&self) -> &Header;
    /// The message's header, to fill in before sending.
    fn header_mut(&mut self) -> &mut Header;

    /// The JSON Schema of this type, as JSON text (draft 7, as Foxglove and MCAP expect).
    fn json_schema() -> String {
        let schema = schemars::schema_for!(Self);
        serde_json::to_string(&schema).unwrap_or_else(|_| "{}".to_string())
    }
}

/// Why a payload could not be decoded.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DecodeError {
    /// The bytes are not UTF-8 JSON of the expected shape.
    #[error("malformed {schema} payload on `{key}`: {reason}")]
    Malformed {
        /// Key expression the payload arrived on.
        key: String,
        /// Schema name that was expected.
        schema: &'static str,
        /// What the JSON parser said.
        reason: String,
    },
    /// The payload is well formed but carries another schema version.
    #[error(
        "{schema} payload on `{key}` has schema version {found}, this build speaks {expected}"
    )]
    Version {
        /// Key expression the payload arrived on.
        key: String,
        /// Schema name that was expected.
        schema: &'static str,
        /// Version found in the payload's header.
        found: u32,
        /// Version this build understands.
        expected: u32,
    },
    /// The payload is larger than the limit for its key.
    #[error("{schema} payload on `{key}` is {size} bytes, over the limit of {limit}")]
    TooLarge {
        /// Key expression the payload arrived on.
        key: String,
        /// Schema name that was expected.
        schema: &'static str,
        /// Size of the payload in bytes.
        size: usize,
        /// The limit in bytes.
        limit: usize,
    },
}

/// Largest payload any sayzen decoder accepts (an observation with a 256×256 RGB-D image
/// fits well inside it).
pub const MAX_PAYLOAD: usize = 8 * 1024 * 1024;

/// Encodes a message as JSON bytes.
pub fn encode<T: Message>(msg: &T) -> Vec<u8> {
    // Serialising plain data structs to a Vec cannot fail: no maps with non-string keys,
    // no custom serialisers that error.
    serde_json::to_vec(msg).unwrap_or_default()
}

#[derive(Deserialize)]
struct VersionProbe {
    header: VersionOnly,
}

#[derive(Deserialize)]
struct VersionOnly {
    version: u32,
}

/// Decodes a payload that arrived on `key` as a `T`, checking its schema version.
pub fn decode<T: Message>(key: &str, bytes: &[u8]) -> Result<T, DecodeError> {
    if bytes.len() > MAX_PAYLOAD {
        return Err(DecodeError::TooLarge {
            key: key.to_string(),
            schema: T::NAME,
            size: bytes.len(),
            limit: MAX_PAYLOAD,
        });
    }
    let version_error = |found: u32| DecodeError::Version {
        key: key.to_string(),
        schema: T::NAME,
        found,
        expected: crate::SCHEMA_VERSION,
    };
    match serde_json::from_slice::<T>(bytes) {
        Ok(msg) if msg.header().version == crate::SCHEMA_VERSION => Ok(msg),
        Ok(msg) => Err(version_error(msg.header().version)),
        Err(err) => {
            // A payload of another version may fail to parse because its shape changed:
            // say so rather than report a confusing missing field.
            if let Ok(probe) = serde_json::from_slice::<VersionProbe>(bytes) {
                if probe.header.version != crate::SCHEMA_VERSION {
                    return Err(version_error(probe.header.version));
                }
            }
            Err(DecodeError::Malformed {
                key: key.to_string(),
                schema: T::NAME,
                reason: err.to_string(),
            })
        }
    }
}
