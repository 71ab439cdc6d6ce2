//! What several commands share: the all-in-one stack, serving actors until Ctrl-C, the
//! skills' source, checks of user input, the recording's default path and metadata, and
//! how a plan's events print.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::Result;
use sayzen_planner::suite;
use sayzen_schemas::vocab::{Clock, Predicate, SKILLS};
use sayzen_schemas::{
    EpisodeSpec, Header, Keys, PlanEvent, PlanEventKind, PlanStatus, SceneSpec, WorldState,
};
use sayzen_sim::SimConfig;

use super::exit::{usage, EXIT_OK};
use crate::bus;
use crate::net::{Role, ZenohArgs};
use crate::planner_actor::{PlannerConfig, SharedScorer};
use crate::sim_actor::SimActorConfig;
use crate::stack::{SkillSource, Stack, StackConfig};

/// What advances the sim: lockstep by default, the wall clock when asked.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ClockArgs {
    /// Tick on the wall clock (real-time use, hardware) instead of in lockstep with the
    /// skill that drives the sim.
    #[arg(long)]
    pub wall_clock: bool,
    /// The wall clock's speed relative to real time, in (0, 1000] (implies --wall-clock).
    #[arg(long, value_name = "X")]
    pub speed: Option<f64>,
}

impl ClockArgs {
    /// The clock asked for; `default_speed` when `--wall-clock` comes without `--speed`.
    pub fn clock(&self, default_speed: f64) -> Result<Clock> {
        if !self.wall_clock && self.speed.is_none() {
            return Ok(Clock::Lockstep);
        }
        let speed = self.speed.unwrap_or(default_speed);
        if !(speed.is_finite() && speed > 0.0 && speed <= 1000.0) {
            return Err(usage("--speed must be in (0, 1000]"));
        }
        Ok(Clock::Wall { speed })
    }
}

/// Checks an instruction from the command line.
pub fn check_text(instruction: &str) -> Result<&str> {
    sayzen_planner::prompt::check_instruction(instruction).map_err(|e| usage(e.to_string()))
}

/// Checks `--success` predicates.
pub fn check_predicates(success: &[String]) -> Result<()> {
    for p in success {
        Predicate::parse(p).map_err(|e| usage(format!("--success: {e}")))?;
    }
    Ok(())
}

/// The keys of `z`'s robot, or a usage error.
pub fn keys_of(z: &ZenohArgs) -> Result<Keys> {
    z.keys().map_err(|e| usage(e.to_string()))
}

/// Facts about this build and command, stored as recording metadata.
pub fn build_info(command: &str) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("sayzen_version".into(), env!("CARGO_PKG_VERSION").into());
    m.insert("command".into(), command.into());
    m.insert(
        "schema_version".into(),
        sayzen_schemas::SCHEMA_VERSION.to_string(),
    );
    m
}

/// `runs/<UTC date>-<time>-<ms>.mcap`, e.g. `runs/20261215-004202-123.mcap`.
pub fn default_recording_path() -> String {
    let stamp = humantime::format_rfc3339_millis(std::time::SystemTime::now()).to_string();
    // 2026-12-15T00:42:02.123Z
    let compact: String = stamp
        .trim_end_matches('Z')
        .chars()
        .filter(|c| *c != '-' && *c != ':')
        .map(|c| if c == 'T' || c == '.' { '-' } else { c })
        .collect();
    format!("runs/{compact}.mcap")
}

/// The folder of the learned policies: `--policies`, else `./models` if it holds them,
/// else the repository's `models/`.
pub fn policy_dir(flag: Option<&str>) -> std::path::PathBuf {
    if let Some(p) = flag {
        return p.into();
    }
    let here = std::path::PathBuf::from("models");
    if here.join("pick-film.safetensors").exists() {
        return here;
    }
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// Learned policies unless `--experts`; when no trained weights are there, the scripted
/// experts, saying so.
pub fn skill_source(experts: bool, policies: Option<&str>) -> SkillSource {
    if experts {
        return SkillSource::Experts;
    }
    let dir = policy_dir(policies);
    let have = SKILLS
        .iter()
        .all(|s| dir.join(format!("{s}-film.safetensors")).exists());
    if !have && policies.is_none() {
        tracing::warn!(
            "no learned policies in {} (train them with `sayzen train`); using the scripted experts",
            dir.display()
        );
        return SkillSource::Experts;
    }
    SkillSource::Learned {
        dir,
        variant: "film".into(),
    }
}

/// What `demo`, `run` and `eval` start in their own process.
pub struct HostStack {
    /// The first scene.
    pub scene: SceneSpec,
    /// What advances the sim.
    pub clock: Clock,
    /// What drives the skills.
    pub source: SkillSource,
    /// Where to record (`None`: the default path).
    pub record: Option<String>,
    /// The command, for the recording's metadata.
    pub command: String,
    /// The planner, if any.
    pub planner: Option<(SharedScorer, PlannerConfig)>,
}

impl HostStack {
    /// Opens the host session and starts sim, skills, recorder and (when given) planner
    /// in it.
    pub async fn start(self, z: &ZenohArgs, keys: &Keys) -> Result<(zenoh::Session, Stack)> {
        let path = self.record.unwrap_or_else(default_recording_path);
        let session = z.open(Role::Host).await?;
        let sim = SimActorConfig {
            sim: SimConfig::default(),
            scene: self.scene,
            clock: self.clock,
            viz_every: 1,
        };
        let mut cfg = StackConfig::full(sim, Some(path));
        cfg.source = self.source;
        cfg.planner = self.planner;
        if let Some(r) = cfg.recorder.as_mut() {
            r.info = build_info(&self.command);
        }
        let stack = Stack::start(&session, keys, cfg).await?;
        Ok((session, stack))
    }
}

/// Runs `cfg`'s actors on a session of `role` until Ctrl-C.
pub async fn serve(z: &ZenohArgs, role: Role, cfg: StackConfig) -> Result<u8> {
    let keys = keys_of(z)?;
    let session = z.open(role).await?;
    let stack = Stack::start(&session, &keys, cfg).await?;
    tracing::info!("running; Ctrl-C to stop");
    let _ = tokio::signal::ctrl_c().await;
    tracing::info!("stopping");
    if let Some(status) = stack.stop().await? {
        tracing::info!(
            "recorded {} channels to {}",
            status.channels.len(),
            status.path
        );
    }
    let _ = session.close().await;
    Ok(EXIT_OK)
}

/// Resets the sim to `scene`.
pub async fn reset(session: &zenoh::Session, keys: &Keys, scene: &SceneSpec) -> Result<WorldState> {
    let spec = EpisodeSpec::request(Header::new("cli"), scene.clone());
    bus::request(session, &keys.sim_reset(), &spec, Duration::from_secs(5)).await
}

/// Prints a plan's events as they come, on stderr: each chosen step with its top
/// candidates, each step's end, the plan's end.
pub fn print_event(ev: &PlanEvent) {
    match &ev.kind {
        PlanEventKind::StepChosen { step, .. } => {
            let mut c = step.candidates.clone();
            c.sort_by(|a, b| b.score.total_cmp(&a.score));
            eprintln!("step: {}", step.text);
            for x in c.iter().take(4) {
                eprintln!(
                    "    {:<32} llm {:>7.3} (p {:.3})  affordance {:.3}  score {:.3}",
                    x.text, x.llm_logprob, x.llm_prob, x.affordance, x.score
                );
            }
        }
        PlanEventKind::StepFinished {
            index,
            outcome,
            reason,
        } => eprintln!(
            "step {}: {outcome}{}",
            index + 1,
            reason
                .as_deref()
                .map(|r| format!(" ({r})"))
                .unwrap_or_default()
        ),
        PlanEventKind::Question {
            question, options, ..
        } => {
            eprintln!("the planner asks: {question}");
            for (i, o) in options.iter().enumerate() {
                eprintln!("    {}. {o}", i + 1);
            }
        }
        PlanEventKind::Answered { option } => match option {
            Some(o) => eprintln!("answered: {o}"),
            None => eprintln!("answered: none of these"),
        },
        PlanEventKind::PlanDone { state } => eprintln!("plan {}: {state}", ev.plan_id),
        PlanEventKind::StepStarted { .. } | PlanEventKind::PlanStarted { .. } => {}
    }
}

/// A plan's steps in words, one a line: `  1. pick up the blue block (succeeded)`.
pub fn step_lines(status: &sayzen_schemas::PlanStatus) -> Vec<String> {
    status
        .steps
        .iter()
        .enumerate()
        .map(|(i, s)| match s.outcome {
            Some(o) => format!("  {}. {} ({o})", i + 1, s.text),
            None if s.text == sayzen_schemas::vocab::DONE => format!("  {}. done", i + 1),
            None => format!("  {}. {} (not finished)", i + 1, s.text),
        })
        .collect()
}

/// Judges an episode whose plan ended with `status` on the world as it is now, and
/// prints its line on stderr.
pub async fn judge(
    session: &zenoh::Session,
    keys: &Keys,
    ep: &suite::Episode,
    status: &PlanStatus,
    started: Instant,
    asked: bool,
) -> Result<suite::EpisodeResult> {
    let world: WorldState = bus::get(
        session,
        &keys.sim_state(),
        std::time::Duration::from_secs(5),
    )
    .await?;
    let r = ep.judge(status, &world, started.elapsed().as_secs_f64(), asked);
    eprintln!(
        "{:<24} plan {:<5} exec {:<5} {:>5.1} s  {}{} — {}",
        r.id,
        r.planning_success,
        r.execution_success,
        r.seconds,
        if r.asked { "(asked) " } else { "" },
        r.planned.join(", "),
        r.end
    );
    Ok(r)
}
