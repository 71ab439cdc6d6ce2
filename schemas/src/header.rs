//! The header every sayzen message carries, and a stamper that numbers them per channel.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Common header of every sayzen message.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Eq, Default)]
pub struct Header {
    /// Schema version of the message (see [`crate::SCHEMA_VERSION`]).
    pub version: u32,
    /// Sequence number, per publisher and key, starting at 0 and increasing by one.
    pub seq: u64,
    /// Simulation tick the message refers to (0 where none applies).
    pub tick: u64,
    /// Wall time at the sender, nanoseconds since the Unix epoch (0 inside the pure crates).
    pub stamp_ns: u64,
    /// The sending actor, e.g. `sim`, `skills/pick`, `planner`, `cli`.
    pub source: String,
    /// The plan this message belongs to, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan: Option<String>,
    /// The skill goal this message belongs to, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<String>,
}

impl Header {
    /// A header of the current schema version from `source`, numbered 0, no tick or time.
    pub fn new(source: impl Into<String>) -> Self {
        Header {
            version: crate::SCHEMA_VERSION,
            source: source.into(),
            ..Header::default()
        }
    }

    /// The same header, belonging to plan `plan`.
    pub fn with_plan(mut self, plan: impl Into<String>) -> Self {
        self.plan = Some(plan.into());
        self
    }
}

/// Hands out headers for one publisher: increasing sequence numbers, the given tick and time.
///
/// The wall time is passed in by the caller, so that pure crates stay free of the clock.
#[derive(Clone, Debug)]
pub struct Stamper {
    source: String,
    next_seq: u64,
}

impl Stamper {
    /// A stamper for `source` whose first header has sequence number 0.
    pub fn new(source: impl Into<String>) -> Self {
        Stamper {
            source: source.into(),
            next_seq: 0,
        }
    }

    /// The next header: sequence number, then `tick` and `stamp_ns` as given.
    pub fn next(&mut self, tick: u64, stamp_ns: u64) -> Header {
        let seq = self.next_seq;
        self.next_seq += 1;
        Header {
            version: crate::SCHEMA_VERSION,
            seq,
            tick,
            stamp_ns,
            source: self.source.clone(),
            plan: None,
            goal: None,
        }
    }
}
