//! The replay publisher: a recording's messages republished on their original keys as
//! the pure `sayzen_recorder::replay::Player` schedules them, answering
//! `replay/control` between messages.

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::Result;
use indicatif::ProgressBar;
use sayzen_recorder::replay::{Player, Poll};
use sayzen_recorder::RecordedMessage;
use sayzen_schemas::{Header, ReplayCommand, ReplayControl, ReplayStatus};

use crate::bus::{self, now_ns, Counters, Queryable};

/// The player's status as `replay/control` answers it.
pub fn replay_status(file: &str, p: &Player, now: u64) -> ReplayStatus {
    let s = p.status(now);
    ReplayStatus {
        header: Header::new("replay"),
        file: file.to_string(),
        position_s: s.position_s,
        duration_s: s.duration_s,
        paused: s.paused,
        rate: s.rate,
        sent: s.sent,
        total: s.total as u64,
        loops: s.loops,
        finished: s.finished,
    }
}

/// Publishes `ordered` on `session` as `player` schedules it, answering `control` (if
/// given) between messages, until the end or Ctrl-C.
pub async fn play(
    session: &zenoh::Session,
    ordered: &[&RecordedMessage],
    player: &mut Player,
    control: Option<&Queryable>,
    file: &str,
    bar: &ProgressBar,
) -> Result<()> {
    let mut counters = Counters::new("replay");
    let mut publishers = BTreeMap::new();
    let total = player.status(0).total as u64;
    let mut ctrl_c = std::pin::pin!(tokio::signal::ctrl_c());
    let mut sent = 0u64;
    loop {
        let now = now_ns();
        let wait = match player.poll(now) {
            Poll::Send(i) => {
                let m = ordered[i];
                let topic = m.channel.topic.clone();
                if !publishers.contains_key(&topic) {
                    let p = bus::publisher(session, topic.clone()).await?;
                    publishers.insert(topic.clone(), p);
                }
                if let Some(p) = publishers.get(&topic) {
                    if let Err(e) = p.put(m.data.clone()).await {
                        tracing::warn!("publish {topic}: {e}");
                    }
                }
                sent += 1;
                bar.set_position(sent % total.max(1));
                // Answer control queries between bursts too.
                if !sent.is_multiple_of(256) {
                    continue;
                }
                Duration::ZERO
            }
            Poll::WaitUntil(t) => Duration::from_nanos(t.saturating_sub(now)),
            Poll::Paused => Duration::from_millis(100),
            Poll::Finished => break,
        };
        tokio::select! {
            _ = tokio::time::sleep(wait) => {}
            _ = &mut ctrl_c => break,
            Some(Ok(query)) = async { match control { Some(c) => Some(c.recv_async().await), None => std::future::pending().await } } => {
                let Some(req) = bus::decode_query::<ReplayControl>(&query, &mut counters).await else { continue };
                let now = now_ns();
                match req.command {
                    ReplayCommand::Status => {}
                    ReplayCommand::Pause => player.pause(now),
                    ReplayCommand::Resume => player.resume(now),
                    ReplayCommand::Seek { seconds } => {
                        if let Err(e) = player.seek(now, seconds) {
                            bus::reply_error(&query, "refused", &e.to_string()).await;
                            continue;
                        }
                    }
                }
                bar.set_message(if player.status(now).paused { "(paused)" } else { "" });
                bus::reply(&query, &replay_status(file, player, now)).await;
            }
        }
    }
    Ok(())
}
