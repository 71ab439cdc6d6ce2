//! The recording commands: `replay` (republish a recording on its keys, with
//! `replay/control`), `verify` (re-simulate and re-score), `recover` (a clean file from
//! a damaged one), `inspect` (what a file holds).

use std::time::Duration;

use anyhow::{anyhow, Result};
use indicatif::{ProgressBar, ProgressStyle};
use sayzen_planner::rescore::{self, PlanCheck};
use sayzen_recorder::replay::{Player, ReplayConfig};
use sayzen_recorder::Recording;
use sayzen_schemas::{decode, Keys, PlanEvent};
use sayzen_sim::verify::{self, Record};

use super::common::keys_of;
use super::exit::{internal, usage, Exit, EXIT_FAILED, EXIT_OK};
use super::planner_args::PlannerArgs;
use crate::bus::{self, now_ns};
use crate::net::{Role, ZenohArgs};
use crate::replayer;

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

/// Bad usage when nothing in `rec` is under `keys`' robot but something is under
/// another's: the recording's robot names what to pass.
fn check_robot(file: &str, rec: &Recording, keys: &Keys) -> Result<()> {
    let robots = rec.robots();
    let ours = robots
        .iter()
        .any(|r| format!("{}/{r}", sayzen_schemas::keys::ROOT) == keys.prefix());
    if ours || robots.is_empty() {
        return Ok(());
    }
    let named: Vec<String> = robots.iter().map(|r| format!("`{r}`")).collect();
    Err(usage(format!(
        "{file} holds nothing under {}/ (its messages are under robot {}); pass --robot {}",
        keys.prefix(),
        named.join(", "),
        robots[0]
    )))
}

/// `sayzen replay FILE.mcap`.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The MCAP file.
    file: String,
    /// Multiple of the recorded speed; 0: as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Start again at the end (until Ctrl-C).
    #[arg(long = "loop")]
    looping: bool,
    /// Only these topics (globs: `*` within a chunk, `**` across; matched against the
    /// whole key or the key after `sayzen/<robot>/`). Repeatable.
    #[arg(long, num_args = 1..)]
    topics: Vec<String>,
    /// Seconds from the recording's start to begin at.
    #[arg(long)]
    start: Option<f64>,
    /// Seconds from the recording's start to stop at.
    #[arg(long)]
    end: Option<f64>,
    /// Serve a Foxglove WebSocket of the replayed traffic (default 127.0.0.1:8765).
    #[arg(long, num_args = 0..=1, default_missing_value = crate::foxglove_ws::DEFAULT_ADDR, value_name = "ADDR")]
    viz: Option<String>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl ReplayArgs {
    fn config(&self) -> ReplayConfig {
        ReplayConfig {
            rate: self.rate,
            looping: self.looping,
            topics: self.topics.clone(),
            start_s: self.start,
            end_s: self.end,
        }
    }

    /// Republishes the recording on its keys, spaced as recorded (scaled by the rate),
    /// answering `replay/control` until the end (or Ctrl-C).
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let file = self.file.as_str();
        let rec = load(file)?;
        warn_about(file, &rec);
        let ordered = rec.by_log_time();
        let mut player = Player::new(&ordered, &self.config()).map_err(|e| usage(e.to_string()))?;
        let keys = keys_of(z)?;
        let session = z.open(Role::Host).await?;
        let _viz = match &self.viz {
            Some(addr) => Some(crate::foxglove_ws::serve(&session, &keys, addr).await?),
            None => None,
        };
        let control = bus::queryable(&session, keys.replay_control()).await?;
        // Give peers that connected at open the moment it takes to learn their subscribers,
        // so that the first messages are not published to nobody.
        tokio::time::sleep(SETTLE).await;
        let total = player.status(0).total as u64;
        let bar = if self.json {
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
        replayer::play(&session, &ordered, &mut player, Some(&control), file, &bar).await?;
        bar.finish_and_clear();
        let secs = started.elapsed().as_secs_f64();
        let status = replayer::replay_status(file, &player, now_ns());
        let recorded_s = ordered
            .last()
            .zip(ordered.first())
            .map_or(0.0, |(l, f)| (l.log_time - f.log_time) as f64 / 1e9);
        if self.json {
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
}

/// `sayzen verify FILE.mcap`.
#[derive(clap::Args, Debug)]
pub struct VerifyArgs {
    /// The MCAP file.
    file: String,
    #[command(flatten)]
    planner: PlannerArgs,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl VerifyArgs {
    /// Re-simulates every recorded episode and re-scores every recorded plan;
    /// "identical" (exit 0) or the first difference (exit 1).
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let file = self.file.as_str();
        let rec = load(file)?;
        warn_about(file, &rec);
        let keys = keys_of(z)?;
        check_robot(file, &rec, &keys)?;
        let records =
            sim_records(&rec, keys.prefix()).map_err(|e| usage(format!("{file}: {e}")))?;
        // Both are CPU work: the physics, then the language model; the recording moves in.
        let (prefix, planner) = (keys.prefix().to_string(), self.planner.clone());
        let (sim, plans) = tokio::task::spawn_blocking(move || {
            let sim = verify::verify(&records);
            (sim, rescore_plans(&rec, &prefix, &planner))
        })
        .await?;
        let plans = match plans {
            Ok(p) => p,
            Err(e) if e.downcast_ref::<Exit>().is_some() => return Err(e),
            Err(e) => return Err(e.context("re-scoring")),
        };
        let sim_ok = matches!(&sim, Ok(v) if v.identical());
        let plans_ok = plans.iter().all(|p| p.mismatch.is_none());
        let identical = sim_ok && plans_ok;
        if self.json {
            println!(
                "{}",
                serde_json::json!({
                    "file": file,
                    "identical": identical,
                    "simulation": match &sim { Ok(v) => serde_json::to_value(v)?, Err(e) => serde_json::json!({"error": e.to_string()}) },
                    "plans": plans,
                })
            );
        } else {
            match &sim {
                Ok(v) => {
                    println!(
                        "simulation: {} episodes ({} in lockstep), {} observations and {} commands re-simulated{}",
                        v.episodes,
                        v.lockstep,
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
    // Without --llm, the known model the recording names (SmolLM2 or Gemma 3).
    let mut planner = planner.clone();
    if planner.llm.is_none() {
        let gemma = &sayzen_skills::models::GEMMA3.files[0].sha256;
        if started.values().any(|(_, s)| s.model_sha256 == *gemma) {
            planner.llm = Some("gemma".into());
        }
    }
    let path = planner.model_path()?;
    let sha = sayzen_skills::models::sha256_file(&path).map_err(anyhow::Error::from)?;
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
    planner.kernel = Some(rescore::recorded_kernel(&started).map_err(|e| usage(e.to_string()))?);
    let (scorer, cfg) = planner.load()?;
    for (plan, (_, s)) in &started {
        if s.adapter_sha256 != cfg.plan.scoring.adapter_sha256 {
            let named = |name: &str, sha: &str| match sha {
                "" => "the base model".to_string(),
                _ => format!("adapter {name} (sha256 {sha})"),
            };
            return Err(usage(format!(
                "plan {plan} was scored with {}, but this planner loads {}: pass the same adapter with --llm-adapter (or `none`)",
                named(&s.adapter, &s.adapter_sha256),
                named(&cfg.plan.scoring.adapter, &cfg.plan.scoring.adapter_sha256)
            )));
        }
    }
    let mut scorer = scorer
        .lock()
        .map_err(|_| anyhow!("the model lock is poisoned"))?;
    rescore::check_plans(&events, &started, |instruction, scene, history, texts| {
        scorer.step(scene, instruction, history, texts)
    })
    .map_err(anyhow::Error::from)
}

/// `sayzen recover IN.mcap OUT.mcap`.
#[derive(clap::Args, Debug)]
pub struct RecoverArgs {
    /// The damaged MCAP file.
    input: String,
    /// The file to write.
    output: String,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl RecoverArgs {
    /// Writes a clean, indexed copy of every readable message.
    pub fn run(self) -> Result<u8> {
        let (input, output) = (self.input.as_str(), self.output.as_str());
        let rec = load(input)?;
        if std::path::Path::new(input).canonicalize().ok()
            == std::path::Path::new(output).canonicalize().ok()
        {
            return Err(usage("recover writes a new file: OUT must not be IN"));
        }
        let file = std::fs::File::create(output)
            .map_err(|e| usage(format!("cannot create {output}: {e}")))?;
        let done = sayzen_recorder::recover(&rec, input, std::io::BufWriter::new(file))
            .map_err(|e| internal(e.to_string()))?;
        if self.json {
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
}

/// `sayzen inspect FILE.mcap`.
#[derive(clap::Args, Debug)]
pub struct InspectArgs {
    /// The MCAP file.
    file: String,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl InspectArgs {
    /// Prints the channels, schemas, counts, duration and gaps.
    pub fn run(self) -> Result<u8> {
        let file = self.file.as_str();
        let bytes = std::fs::read(file).map_err(|e| usage(format!("cannot read {file}: {e}")))?;
        let ins = sayzen_recorder::inspect(file, &bytes).map_err(|e| usage(e.to_string()))?;
        if self.json {
            println!("{}", serde_json::to_string_pretty(&ins)?);
            return Ok(EXIT_OK);
        }
        println!(
            "{}: {} bytes, {} messages over {:.2} s",
            ins.path, ins.size, ins.messages, ins.duration_s
        );
        if ins.truncated {
            println!(
                "warning: the file is truncated (its writer did not finish): {}; `sayzen recover` writes a clean copy",
                ins.error.as_deref().unwrap_or("no footer")
            );
        }
        println!(
            "{:<48} {:<26} {:>8} {:>12} {:>6}",
            "channel", "schema", "messages", "bytes", "gaps"
        );
        for c in &ins.channels {
            println!(
                "{:<48} {:<26} {:>8} {:>12} {:>6}",
                c.topic, c.schema, c.messages, c.bytes, c.gaps
            );
        }
        if ins.gaps > 0 {
            println!("warning: {} messages missing by sequence number", ins.gaps);
        }
        Ok(EXIT_OK)
    }
}
