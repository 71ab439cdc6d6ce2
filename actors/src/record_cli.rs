//! The recording commands: `replay` (republish a recording on its keys, with
//! `replay/control`), `verify` (re-simulate and re-score), `recover` (a clean file from
//! a damaged one).

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::{anyhow, Result};
use indicatif::{ProgressBar, ProgressStyle};
use sayzen_planner::rescore::{self, PlanCheck};
use sayzen_recorder::replay::{Player, Poll, ReplayConfig};
use sayzen_recorder::{RecordedMessage, Recording};
use sayzen_schemas::{decode, Header, PlanEvent, ReplayCommand, ReplayControl, ReplayStatus};
use sayzen_sim::verify::{self, Record, Verdict};
use zenoh::qos::CongestionControl;

use crate::bus::{self, now_ns, Counters};
use crate::cli::{usage, EXIT_FAILED, EXIT_INTERNAL, EXIT_OK};
use crate::net::{Role, ZenohArgs};
use crate::plan_cli::PlannerArgs;

/// How long a replay waits after opening its session before it publishes.
const SETTLE: Duration = Duration::from_millis(500);

/// Reads a recording, complete or damaged; a file that is not MCAP is bad input.
pub fn load(file: &str) -> Result<Recording> {
    let bytes = std::fs::read(file).map_err(|e| usage(format!("cannot read {file}: {e}")))?;
    sayzen_recorder::read(file, &bytes).map_err(|e| usage(e.to_string()))
}

/// Warns on stderr about a damaged file and about lost messages.
fn warn_about(file: &str, rec: &Recording) {
    if rec.truncated {
        eprintln!(
            "warning: {file} is truncated (its recorder did not finish): {}; `sayzen recover` writes a clean copy",
            rec.error.as_deref().unwrap_or("no footer")
        );
    }
    for (topic, n) in rec.gaps().into_iter().filter(|(_, n)| *n > 0) {
        eprintln!("warning: {n} messages on {topic} were lost before the recorder (sequence gaps)");
    }
}

/// `sayzen replay`'s options.
#[derive(Clone, Debug)]
pub struct ReplayArgs {
    /// Schedule settings.
    pub cfg: ReplayConfig,
    /// Serve a Foxglove WebSocket on this address.
    pub viz: Option<String>,
    /// Print one JSON document at the end.
    pub json: bool,
}

fn replay_status(file: &str, p: &Player, now: u64) -> ReplayStatus {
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

/// `sayzen replay FILE`: republishes the recording on its keys, spaced as recorded
/// (scaled by the rate), answering `replay/control` until the end (or Ctrl-C).
pub async fn replay(z: &ZenohArgs, file: &str, args: ReplayArgs) -> Result<u8> {
    let rec = load(file)?;
    warn_about(file, &rec);
    let ordered = rec.by_log_time();
    let mut player = Player::new(&ordered, &args.cfg).map_err(|e| usage(e.to_string()))?;
    let keys = z.keys().map_err(|e| usage(e.to_string()))?;
    let session = z.open(Role::Host).await?;
    let _viz = match &args.viz {
        Some(addr) => Some(crate::foxglove_ws::serve(&session, &keys, addr).await?),
        None => None,
    };
    let control = session
        .declare_queryable(keys.replay_control())
        .await
        .map_err(|e| anyhow!("{e}"))?;
    // Give peers that connected at open the moment it takes to learn their subscribers,
    // so that the first messages are not published to nobody.
    tokio::time::sleep(SETTLE).await;
    let total = player.status(0).total as u64;
    let bar = if args.json {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} messages {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    play(&session, &ordered, &mut player, Some(&control), file, &bar).await?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    let status = replay_status(file, &player, now_ns());
    let recorded_s = ordered
        .last()
        .zip(ordered.first())
        .map_or(0.0, |(l, f)| (l.log_time - f.log_time) as f64 / 1e9);
    if args.json {
        println!(
            "{}",
            serde_json::json!({"status": status, "seconds": secs, "recorded_seconds": recorded_s})
        );
    } else {
        println!(
            "replayed {} messages of {file} in {secs:.2} s ({:.1}× the recorded {recorded_s:.2} s)",
            status.sent,
            if secs > 0.0 { recorded_s / secs } else { 0.0 }
        );
    }
    // Let the last samples leave before the session closes.
    tokio::time::sleep(Duration::from_millis(200)).await;
    let _ = session.close().await;
    Ok(EXIT_OK)
}

/// Publishes `ordered` on `session` as `player` schedules it, answering `control` (if
/// given) between messages, until the end or Ctrl-C.
pub async fn play(
    session: &zenoh::Session,
    ordered: &[&RecordedMessage],
    player: &mut Player,
    control: Option<
        &zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    >,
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
                    let p = session
                        .declare_publisher(topic.clone())
                        .congestion_control(CongestionControl::Block)
                        .await
                        .map_err(|e| anyhow!("declare publisher {topic}: {e}"))?;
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

/// Sim messages of a recording for re-simulation, in log-time order.
fn sim_records(rec: &Recording, robot_prefix: &str) -> Result<Vec<Record>> {
    let key = |rest: &str| format!("{robot_prefix}/{rest}");
    let (episode, obs, cmd) = (key("sim/episode"), key("sim/obs"), key("sim/cmd"));
    let mut out = Vec::new();
    for m in rec.by_log_time() {
        let t = m.channel.topic.as_str();
        let r = if t == episode {
            Record::Episode(decode(t, &m.data)?)
        } else if t == obs {
            Record::Obs(Box::new(decode(t, &m.data)?))
        } else if t == cmd {
            Record::Cmd(decode(t, &m.data)?)
        } else {
            continue;
        };
        out.push(r);
    }
    Ok(out)
}

/// The plans of a recording, re-scored with the model `planner` names (which must be
/// the one each plan recorded, by sha256).
fn rescore_plans(
    rec: &Recording,
    robot_prefix: &str,
    planner: &PlannerArgs,
) -> Result<Vec<PlanCheck>> {
    let topic = format!("{robot_prefix}/planner/events");
    let mut events: Vec<PlanEvent> = Vec::new();
    for m in rec.by_log_time() {
        if m.channel.topic == topic {
            events.push(decode(&topic, &m.data)?);
        }
    }
    let started = rescore::started(&events);
    if started.is_empty() {
        return Ok(Vec::new());
    }
    let path = planner.model_path()?;
    let sha = sayzen_skills::models::sha256_file(&path).map_err(|e| anyhow!("{e}"))?;
    for (plan, (_, s)) in &started {
        if s.model_sha256 != sha {
            return Err(usage(format!(
                "plan {plan} was scored with {} (sha256 {}), but {} has sha256 {sha}: pass the same model with --llm",
                s.model,
                s.model_sha256,
                path.display()
            )));
        }
    }
    let (scorer, _) = planner.load()?;
    let mut scorer = scorer
        .lock()
        .map_err(|_| anyhow!("the model lock is poisoned"))?;
    rescore::check_plans(&events, &started, |instruction, history, texts| {
        scorer.step(instruction, history, texts)
    })
    .map_err(|e| anyhow!("{e}"))
}

/// `sayzen verify FILE`: re-simulates every recorded episode and re-scores every
/// recorded plan; "identical" (exit 0) or the first difference (exit 1).
pub async fn verify(z: &ZenohArgs, file: &str, planner: &PlannerArgs, json: bool) -> Result<u8> {
    let rec = load(file)?;
    warn_about(file, &rec);
    let keys = z.keys().map_err(|e| usage(e.to_string()))?;
    let records = sim_records(&rec, keys.prefix()).map_err(|e| usage(format!("{file}: {e}")))?;
    // Both are CPU work: the physics, then the language model; the recording moves in.
    let (prefix, planner) = (keys.prefix().to_string(), planner.clone());
    let (sim, plans) = tokio::task::spawn_blocking(move || {
        let sim: std::result::Result<Verdict, String> =
            verify::verify(&records).map_err(|e| e.to_string());
        (sim, rescore_plans(&rec, &prefix, &planner))
    })
    .await?;
    let plans = match plans {
        Ok(p) => p,
        Err(e) if e.downcast_ref::<crate::cli::Exit>().is_some() => return Err(e),
        Err(e) => return Err(anyhow!("re-scoring: {e}")),
    };
    let sim_ok = matches!(&sim, Ok(v) if v.identical());
    let plans_ok = plans.iter().all(|p| p.mismatch.is_none());
    let identical = sim_ok && plans_ok;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "file": file,
                "identical": identical,
                "simulation": match &sim { Ok(v) => serde_json::to_value(v)?, Err(e) => serde_json::json!({"error": e}) },
                "plans": plans,
            })
        );
    } else {
        match &sim {
            Ok(v) => {
                println!(
                    "simulation: {} episodes, {} observations and {} commands re-simulated{}",
                    v.episodes,
                    v.observations,
                    v.commands,
                    if v.skipped > 0 {
                        format!(
                            " ({} observations before the first episode skipped)",
                            v.skipped
                        )
                    } else {
                        String::new()
                    }
                );
                if let Some(d) = &v.divergence {
                    println!(
                        "simulation diverges: episode {}, tick {}, field {} (recorded {}, re-simulated {})",
                        d.episode, d.tick, d.field, d.recorded, d.resimulated
                    );
                }
            }
            Err(e) => println!("simulation cannot be verified: {e}"),
        }
        for p in &plans {
            println!(
                "plan {}: {} steps re-scored, largest log-prob difference {:.2e}, score {:.2e}{}",
                p.plan_id,
                p.steps,
                p.max_logprob_diff,
                p.max_score_diff,
                p.mismatch
                    .as_deref()
                    .map(|m| format!(" — differs: {m}"))
                    .unwrap_or_default()
            );
        }
        println!(
            "{}",
            if identical {
                "identical"
            } else {
                "not identical"
            }
        );
    }
    Ok(if identical { EXIT_OK } else { EXIT_FAILED })
}

/// `sayzen recover IN OUT`.
pub fn recover(input: &str, output: &str, json: bool) -> Result<u8> {
    let rec = load(input)?;
    if std::path::Path::new(input).canonicalize().ok()
        == std::path::Path::new(output).canonicalize().ok()
    {
        return Err(usage("recover writes a new file: OUT must not be IN"));
    }
    let file =
        std::fs::File::create(output).map_err(|e| usage(format!("cannot create {output}: {e}")))?;
    let done = sayzen_recorder::recover(&rec, input, std::io::BufWriter::new(file))
        .map_err(|e| internal(e.to_string()))?;
    if json {
        println!(
            "{}",
            serde_json::json!({"input": input, "output": output, "recovered": done})
        );
    } else {
        println!(
            "{output}: {} messages on {} channels recovered from {input}{}",
            done.messages,
            done.channels,
            if done.truncated {
                format!(
                    " (it was truncated: {})",
                    done.error.as_deref().unwrap_or("no footer")
                )
            } else {
                " (it was complete)".into()
            }
        );
    }
    Ok(EXIT_OK)
}

/// An internal error (exit status 3).
fn internal(message: String) -> anyhow::Error {
    crate::cli::Exit {
        code: EXIT_INTERNAL,
        message,
    }
    .into()
}
