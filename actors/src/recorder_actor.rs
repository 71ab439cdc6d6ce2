//! The recorder actor: subscribes to the bus and hands every sample to
//! `sayzen_recorder::Recorder`; answers `recorder/status`; finishes the file on shutdown.

use std::collections::BTreeMap;

use anyhow::Result;
use sayzen_recorder::{Recorder, RecorderConfig};
use sayzen_schemas::{Keys, RecorderStatus};
use tokio::sync::watch;
use zenoh::Session;

use crate::bus::{self, now_ns};

/// Samples the recorder's subscriber holds while the writer is busy.
const SUBSCRIBER_QUEUE: usize = 1 << 16;

/// Where and what to record.
#[derive(Clone, Debug)]
pub struct RecorderActorConfig {
    /// The MCAP file to write.
    pub path: String,
    /// Key expression to subscribe to; `None` records `sayzen/<robot>/**`.
    pub topics: Option<String>,
    /// File metadata: build, command line, configuration.
    pub info: BTreeMap<String, String>,
}

/// Runs the recorder until `shutdown` turns true, then finishes the file and returns its
/// final counters.
pub async fn run(
    session: Session,
    keys: Keys,
    cfg: RecorderActorConfig,
    mut shutdown: watch::Receiver<bool>,
    ready: Option<tokio::sync::oneshot::Sender<()>>,
) -> Result<RecorderStatus> {
    let z = |e: zenoh::Error| anyhow::Error::from_boxed(e);
    let robot = keys.prefix().trim_start_matches("sayzen/").to_string();
    let rec_cfg = RecorderConfig {
        robot,
        info: cfg.info.clone(),
        ..Default::default()
    };
    let mut rec = Recorder::create(&cfg.path, rec_cfg)?;
    let topics = cfg.topics.clone().unwrap_or_else(|| keys.all());
    // A deep queue: a burst waits here rather than pushing back on the network.
    let sub = session
        .declare_subscriber(&topics)
        .with(zenoh::handlers::FifoChannel::new(SUBSCRIBER_QUEUE))
        .await
        .map_err(z)?;
    let status_q = bus::queryable(&session, keys.recorder_status()).await?;
    let _token = bus::alive_token(&session, &keys, sayzen_schemas::vocab::RECORDER).await?;
    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    tracing::info!("recording {topics} to {}", cfg.path);
    let mut ticker = tokio::time::interval(rec.poll_interval());
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => break,
            Ok(sample) = sub.recv_async() => {
                let key = sample.key_expr().as_str();
                rec.record(key, &sample.payload().to_bytes(), now_ns())?;
            }
            _ = ticker.tick() => rec.poll(now_ns())?,
            Ok(query) = status_q.recv_async() => bus::reply(&query, &rec.status()).await,
        }
    }
    // Take what is still queued before closing.
    while let Ok(Some(sample)) = sub.try_recv() {
        rec.record(
            sample.key_expr().as_str(),
            &sample.payload().to_bytes(),
            now_ns(),
        )?;
    }
    let status = rec.finish(now_ns())?;
    tracing::info!("recording closed: {}", cfg.path);
    Ok(status)
}
