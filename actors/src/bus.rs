//! Small helpers every actor uses: wall time, publishing and querying typed messages,
//! replying with typed errors, and the counters behind `status/<actor>`.

use std::collections::BTreeMap;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Result};
use sayzen_schemas::{decode, encode, ActorStatus, DecodeError, ErrorReply, Header, Message};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::Query;
use zenoh::Session;

/// How long an actor or a client waits for one answer on the bus.
pub const ASK: Duration = Duration::from_secs(10);

/// Wall time in ns since the Unix epoch.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Counters of one actor: messages handled and malformed payloads refused, per key.
#[derive(Clone, Debug, Default)]
pub struct Counters {
    actor: String,
    handled: BTreeMap<String, u64>,
    malformed: BTreeMap<String, u64>,
    refused: BTreeMap<String, u64>,
    last_error: Option<String>,
}

impl Counters {
    /// Counters for `actor`.
    pub fn new(actor: &str) -> Self {
        Counters {
            actor: actor.to_string(),
            ..Default::default()
        }
    }

    /// One message on `key` handled.
    pub fn handled(&mut self, key: &str) {
        *self.handled.entry(key.to_string()).or_default() += 1;
    }

    /// One malformed payload on `key` refused: logged with its reason and counted.
    pub fn malformed(&mut self, key: &str, err: &DecodeError) {
        tracing::warn!(actor = %self.actor, "refused: {err}");
        *self.malformed.entry(key.to_string()).or_default() += 1;
        self.last_error = Some(err.to_string());
    }

    /// One well-formed request on `key` refused (`why`): logged and counted.
    pub fn refused(&mut self, key: &str, why: &str) {
        tracing::info!(actor = %self.actor, "refused on {key}: {why}");
        *self.refused.entry(key.to_string()).or_default() += 1;
        self.last_error = Some(why.to_string());
    }

    /// Malformed payloads refused on all keys.
    pub fn malformed_total(&self) -> u64 {
        self.malformed.values().sum()
    }

    /// As the status message.
    pub fn status(&self) -> ActorStatus {
        ActorStatus {
            header: Header::new(&self.actor),
            actor: self.actor.clone(),
            handled: self.handled.clone(),
            malformed: self.malformed.clone(),
            refused: self.refused.clone(),
            last_error: self.last_error.clone(),
        }
    }
}

/// The payload bytes of a query (empty if it has none).
pub fn query_bytes(query: &Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().to_vec())
        .unwrap_or_default()
}

/// Decodes a query's payload as `T`, counting and answering with an error if it is not one.
pub async fn decode_query<T: Message>(query: &Query, counters: &mut Counters) -> Option<T> {
    let key = query.key_expr().as_str().to_string();
    match decode::<T>(&key, &query_bytes(query)) {
        Ok(msg) => {
            counters.handled(&key);
            Some(msg)
        }
        Err(err) => {
            counters.malformed(&key, &err);
            let code = match err {
                DecodeError::Version { .. } => "version",
                _ => "malformed",
            };
            reply_error(query, code, &err.to_string()).await;
            None
        }
    }
}

/// Replies to a query with a message.
pub async fn reply<T: Message>(query: &Query, msg: &T) {
    if let Err(e) = query.reply(query.key_expr().clone(), encode(msg)).await {
        tracing::warn!("reply on {} failed: {e}", query.key_expr());
    }
}

/// Replies to a query with a typed error.
pub async fn reply_error(query: &Query, code: &str, message: &str) {
    let err = ErrorReply {
        header: Header::new("sayzen"),
        code: code.to_string(),
        message: message.to_string(),
    };
    if let Err(e) = query.reply_err(encode(&err)).await {
        tracing::warn!("error reply on {} failed: {e}", query.key_expr());
    }
}

/// Sends a query carrying `req` to `key` and decodes the first reply as `R`; an error reply
/// becomes an error with its message.
pub async fn request<Q: Message, R: Message>(
    session: &Session,
    key: &str,
    req: &Q,
    timeout: Duration,
) -> Result<R> {
    fetch(session, key, Some(encode(req)), timeout).await
}

/// Sends a query carrying raw bytes to `key` and decodes the first reply as `R`.
pub async fn request_raw<R: Message>(
    session: &Session,
    key: &str,
    payload: Vec<u8>,
    timeout: Duration,
) -> Result<R> {
    fetch(session, key, Some(payload), timeout).await
}

/// Sends a query without a payload to `key` and decodes the first reply as `R`.
pub async fn get<R: Message>(session: &Session, key: &str, timeout: Duration) -> Result<R> {
    fetch(session, key, None, timeout).await
}

async fn fetch<R: Message>(
    session: &Session,
    key: &str,
    payload: Option<Vec<u8>>,
    timeout: Duration,
) -> Result<R> {
    let get = session.get(key).timeout(timeout);
    let replies = match payload {
        Some(p) => get.payload(p).await,
        None => get.await,
    }
    .map_err(|e| anyhow!("query {key}: {e}"))?;
    let Ok(reply) = replies.recv_async().await else {
        bail!("no answer on {key} within {timeout:?}: is the actor running?");
    };
    match reply.result() {
        Ok(sample) => Ok(decode::<R>(key, &sample.payload().to_bytes())?),
        Err(err) => {
            let bytes = err.payload().to_bytes();
            match decode::<ErrorReply>(key, &bytes) {
                Ok(e) => bail!("{key} refused ({}): {}", e.code, e.message),
                Err(_) => bail!("{key} refused: {}", String::from_utf8_lossy(&bytes)),
            }
        }
    }
}

/// Publishes one message on `key`, reliably (see [`publisher`]).
pub async fn put<T: Message>(session: &Session, key: &str, msg: &T) -> Result<()> {
    put_bytes(session, key, encode(msg)).await
}

/// Publishes raw bytes on `key`, reliably (see [`publisher`]).
pub async fn put_bytes(session: &Session, key: &str, bytes: Vec<u8>) -> Result<()> {
    session
        .put(key, bytes)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow!("publish {key}: {e}"))
}

/// Declares a publisher on `key` that blocks rather than drops when the network is
/// congested. zenoh's default drops a sample whose queue is full; sayzen's traffic is
/// small and every message must reach the recorder, so a slow link slows the sender
/// instead of losing data.
pub async fn publisher(session: &Session, key: String) -> Result<Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow!("declare publisher {key}: {e}"))
}

/// Sends a query without a payload to `key` and decodes every reply as `R`, in order;
/// an error reply or one that does not decode is skipped with a warning.
pub async fn get_all<R: Message>(
    session: &Session,
    key: &str,
    timeout: Duration,
) -> Result<Vec<R>> {
    let replies = session
        .get(key)
        .timeout(timeout)
        .await
        .map_err(|e| anyhow!("query {key}: {e}"))?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        match reply.result() {
            Ok(sample) => {
                match decode::<R>(sample.key_expr().as_str(), &sample.payload().to_bytes()) {
                    Ok(r) => out.push(r),
                    Err(e) => tracing::warn!("{key}: {e}"),
                }
            }
            Err(err) => tracing::warn!(
                "{key}: an error reply: {}",
                String::from_utf8_lossy(&err.payload().to_bytes())
            ),
        }
    }
    Ok(out)
}

/// A queryable of one actor's.
pub type Queryable = zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<Query>>;

/// A subscriber whose samples wait in a channel.
pub type Subscriber =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Declares a queryable on `key`.
pub async fn queryable(session: &Session, key: String) -> Result<Queryable> {
    session
        .declare_queryable(key.clone())
        .await
        .map_err(|e| anyhow!("declare queryable {key}: {e}"))
}

/// Declares a subscriber on `key`.
pub async fn subscriber(session: &Session, key: String) -> Result<Subscriber> {
    session
        .declare_subscriber(key.clone())
        .await
        .map_err(|e| anyhow!("declare subscriber {key}: {e}"))
}

/// The key expressions of the live liveliness tokens matching `pattern`, sorted, each
/// once.
pub async fn live_tokens(
    session: &Session,
    pattern: &str,
    timeout: Duration,
) -> Result<Vec<String>> {
    let replies = session
        .liveliness()
        .get(pattern)
        .timeout(timeout)
        .await
        .map_err(|e| anyhow!("liveliness {pattern}: {e}"))?;
    let mut out = Vec::new();
    while let Ok(r) = replies.recv_async().await {
        if let Ok(s) = r.result() {
            out.push(s.key_expr().as_str().to_string());
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Declares the liveliness token `alive/<actor>/<session id>` of an actor: it vanishes
/// when the actor's session does.
pub async fn alive_token(
    session: &Session,
    keys: &sayzen_schemas::Keys,
    actor: &str,
) -> Result<zenoh::liveliness::LivelinessToken> {
    let key = keys.alive(actor, &session.zid().to_string());
    session
        .liveliness()
        .declare_token(key.clone())
        .await
        .map_err(|e| anyhow!("declare liveliness token {key}: {e}"))
}
