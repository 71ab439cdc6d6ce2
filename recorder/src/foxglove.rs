//! The Foxglove WebSocket protocol (`foxglove.websocket.v1`), server side, without the
//! socket: the JSON operations a server sends and receives, the binary message frame, and
//! each connection's subscriptions. The actor that serves it moves the bytes.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The WebSocket subprotocol Foxglove asks for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Binary opcode of a message frame.
pub const OP_MESSAGE_DATA: u8 = 0x01;

/// A channel as advertised.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Channel {
    /// Server-chosen id.
    pub id: u32,
    /// Key expression.
    pub topic: String,
    /// `json`.
    pub encoding: String,
    /// e.g. `foxglove.SceneUpdate`.
    pub schema_name: String,
    /// The JSON Schema, as text.
    pub schema: String,
    /// `jsonschema`.
    pub schema_encoding: String,
}

/// What a client may send.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ClientOp {
    /// Start receiving channels.
    Subscribe {
        /// (subscription id, channel id) pairs.
        subscriptions: Vec<Subscription>,
    },
    /// Stop.
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        /// Subscription ids.
        subscription_ids: Vec<u32>,
    },
}

/// One subscription of a client.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    /// Client-chosen id.
    pub id: u32,
    /// The channel.
    pub channel_id: u32,
}

/// The `serverInfo` operation sent first on every connection.
pub fn server_info(name: &str, session_id: &str) -> String {
    serde_json::json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": session_id,
    })
    .to_string()
}

/// The `advertise` operation for `channels`.
pub fn advertise(channels: &[Channel]) -> String {
    serde_json::json!({"op": "advertise", "channels": channels}).to_string()
}

/// A `status` operation (level 0 info, 1 warning, 2 error).
pub fn status(level: u8, message: &str) -> String {
    serde_json::json!({"op": "status", "level": level, "message": message}).to_string()
}

/// The binary frame carrying one message to one subscription.
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(13 + payload.len());
    out.push(OP_MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&log_time_ns.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Reads a binary message frame: (subscription, log time, payload).
pub fn parse_message_data(frame: &[u8]) -> Option<(u32, u64, &[u8])> {
    if frame.len() < 13 || frame[0] != OP_MESSAGE_DATA {
        return None;
    }
    let sub = u32::from_le_bytes(frame[1..5].try_into().ok()?);
    let t = u64::from_le_bytes(frame[5..13].try_into().ok()?);
    Some((sub, t, &frame[13..]))
}

/// The channels a server has advertised, by topic.
#[derive(Clone, Debug, Default)]
pub struct Channels {
    by_topic: BTreeMap<String, Channel>,
}

impl Channels {
    /// The channel of `topic`, and whether it is new (to be advertised). `schema` gives
    /// the schema name and text of a topic.
    pub fn channel(
        &mut self,
        topic: &str,
        schema: impl FnOnce(&str) -> (String, String),
    ) -> (Channel, bool) {
        if let Some(c) = self.by_topic.get(topic) {
            return (c.clone(), false);
        }
        let (schema_name, schema) = schema(topic);
        let c = Channel {
            id: self.by_topic.len() as u32 + 1,
            topic: topic.to_string(),
            encoding: "json".into(),
            schema_name,
            schema,
            schema_encoding: "jsonschema".into(),
        };
        self.by_topic.insert(topic.to_string(), c.clone());
        (c, true)
    }

    /// Every channel, by id.
    pub fn all(&self) -> Vec<Channel> {
        let mut v: Vec<Channel> = self.by_topic.values().cloned().collect();
        v.sort_by_key(|c| c.id);
        v
    }
}

/// A client's operation that was not understood.
#[derive(Debug, thiserror::Error)]
#[error("operation not understood: {0}")]
pub struct OpError(#[from] serde_json::Error);

/// One connection's subscriptions.
#[derive(Clone, Debug, Default)]
pub struct Subscriptions {
    by_id: BTreeMap<u32, u32>,
}

impl Subscriptions {
    /// Applies a client's text operation; an operation that is not understood is an
    /// error for the client and changes nothing.
    pub fn handle(&mut self, text: &str) -> Result<(), OpError> {
        let op: ClientOp = serde_json::from_str(text)?;
        match op {
            ClientOp::Subscribe { subscriptions } => {
                for s in subscriptions {
                    self.by_id.insert(s.id, s.channel_id);
                }
            }
            ClientOp::Unsubscribe { subscription_ids } => {
                for id in subscription_ids {
                    self.by_id.remove(&id);
                }
            }
        }
        Ok(())
    }

    /// The subscription ids that receive `channel`.
    pub fn of(&self, channel: u32) -> Vec<u32> {
        self.by_id
            .iter()
            .filter(|(_, &c)| c == channel)
            .map(|(&s, _)| s)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_and_subscriptions() {
        let f = message_data(7, 42, b"{}");
        assert_eq!(parse_message_data(&f), Some((7, 42, &b"{}"[..])));
        assert_eq!(parse_message_data(&f[..5]), None);

        let mut ch = Channels::default();
        let (a, new) = ch.channel("sayzen/bot/viz/scene", |_| {
            ("foxglove.SceneUpdate".into(), "{}".into())
        });
        assert!(new && a.id == 1);
        let (b, new) = ch.channel("sayzen/bot/viz/scene", |_| unreachable!());
        assert!(!new && b == a);
        let adv: serde_json::Value = serde_json::from_str(&advertise(&ch.all())).unwrap();
        assert_eq!(adv["channels"][0]["schemaName"], "foxglove.SceneUpdate");
        assert_eq!(adv["channels"][0]["schemaEncoding"], "jsonschema");

        let mut subs = Subscriptions::default();
        subs.handle(
            r#"{"op":"subscribe","subscriptions":[{"id":3,"channelId":1},{"id":4,"channelId":1}]}"#,
        )
        .unwrap();
        assert_eq!(subs.of(1), vec![3, 4]);
        subs.handle(r#"{"op":"unsubscribe","subscriptionIds":[3]}"#)
            .unwrap();
        assert_eq!(subs.of(1), vec![4]);
        assert!(subs.handle("{\"op\":\"fly\"}").is_err());
        assert!(subs.handle("not json").is_err());
        assert_eq!(subs.of(1), vec![4]);
    }
}
