//! Every message that travels on the sayzen bus: its Rust type, its JSON Schema, the key
//! expression it lives under, and the typed error for a payload that is not what it claims.
//!
//! Payloads are JSON. Each sayzen message type implements [`Message`], which gives it a
//! stable schema name (`sayzen.Observation`, …) and a version; [`decode`] checks both and
//! names the key and the problem when a payload is malformed. The `foxglove.*` types on
//! `viz/*` use Foxglove's own JSON Schemas, kept in `foxglove/` beside this crate.

pub mod foxglove;
#[doc(hidden)]
pub mod fuzz;
mod header;
pub mod keys;
mod messages;
pub mod vocab;
mod wire;

pub use header::{Header, Stamper};
pub use keys::Keys;
pub use messages::*;
pub use wire::{decode, encode, DecodeError, Message};

/// The version of every sayzen message schema in this build. A payload whose header carries
/// another version is refused by [`decode`] with [`DecodeError::Version`].
pub const SCHEMA_VERSION: u32 = 1;

/// The JSON Schema text for a schema name: a sayzen type's generated schema, or Foxglove's.
pub fn schema_text(name: &str) -> Option<String> {
    if let Some(s) = foxglove::schema(name) {
        return Some(s.to_string());
    }
    all_schemas()
        .into_iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| s)
}

#[cfg(test)]
mod tests;
