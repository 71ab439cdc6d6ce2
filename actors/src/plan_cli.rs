//! The planning commands: `run` (everything in one process), `eval` (a suite),
//! `planner` (the actor alone) and the clients `instruct`, `status`, `cancel`.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::lookahead::LookaheadConfig;
use sayzen_planner::prompt::PREAMBLE;
use sayzen_planner::select::{Choose, Normalise, SelectConfig};
use sayzen_planner::suite;
use sayzen_schemas::{
    EpisodeSpec, Header, Keys, PlanEvent, PlanEventKind, PlanState, SceneSpec, ScoringInfo,
    WorldState,
};
use sayzen_sim::Predicate;

use crate::bus;
use crate::cli::{usage, EXIT_FAILED, EXIT_OK};
use crate::client;
use crate::net::{Role, ZenohArgs};
use crate::planner_actor::{PlannerConfig, SharedScorer};
use crate::stack::{SkillSource, Stack, StackConfig};

/// The planner's flags, shared by `run`, `eval` and `planner`.
#[derive(clap::Args, Clone, Debug)]
pub struct PlannerArgs {
    /// The language model, a llama GGUF (default: SmolLM2-135M-Instruct, fetched).
    #[arg(long)]
    pub llm: Option<String>,
    /// How the language model's log-likelihoods become a distribution over candidates:
    /// `mean` (softmax of per-token means), `sum` (softmax of sums) or `trie` (decoding
    /// constrained to the candidates).
    #[arg(long, default_value = "trie")]
    pub normalise: String,
    /// How a step is chosen from its score table: `descend` (word by word, into the
    /// branch whose combined scores sum highest) or `best` (the highest combined score).
    #[arg(long, default_value = "descend")]
    pub choose: String,
    /// Failed steps a plan survives (a step whose skill failed is chosen again or another
    /// is); one more fails the plan.
    #[arg(long, default_value_t = SelectConfig::default().retries)]
    pub retries: u32,
    /// The language model alone: every affordance 1 and no look-ahead (a baseline).
    #[arg(long)]
    pub llm_only: bool,
    /// No look-ahead before the first step (refuse only when "done" comes first).
    #[arg(long)]
    pub no_lookahead: bool,
    /// Keep the plans in this file across restarts (`sayzen planner`'s default:
    /// `~/.local/state/sayzen/planner-<robot>.jsonl`; `none`: in memory only).
    #[arg(long)]
    pub state: Option<String>,
}

impl Default for PlannerArgs {
    /// The flags' own defaults.
    fn default() -> Self {
        PlannerArgs {
            llm: None,
            normalise: "trie".into(),
            choose: "descend".into(),
            retries: SelectConfig::default().retries,
            llm_only: false,
            no_lookahead: false,
            state: None,
        }
    }
}

impl PlannerArgs {
    /// The planner settings these flags ask for.
    pub fn config(&self) -> Result<PlannerConfig> {
        let normalise = Normalise::parse(&self.normalise).ok_or_else(|| {
            usage(format!(
                "--normalise `{}`: mean, sum or trie",
                self.normalise
            ))
        })?;
        let choose = Choose::parse(&self.choose)
            .ok_or_else(|| usage(format!("--choose `{}`: descend or best", self.choose)))?;
        let lookahead = (!self.llm_only && !self.no_lookahead).then(|| LookaheadConfig {
            normalise,
            choose,
            ..Default::default()
        });
        Ok(PlannerConfig {
            select: SelectConfig {
                normalise,
                choose,
                retries: self.retries,
                ..Default::default()
            },
            lookahead,
            affordances: !self.llm_only,
            scoring: ScoringInfo {
                normalise: self.normalise.clone(),
                affordances: !self.llm_only,
                choose: self.choose.clone(),
                ..Default::default()
            },
            state: self
                .state
                .as_deref()
                .filter(|s| *s != "none")
                .map(std::path::PathBuf::from),
        })
    }

    /// The language model file these flags name.
    pub fn model_path(&self) -> Result<std::path::PathBuf> {
        Ok(match &self.llm {
            Some(p) => std::path::PathBuf::from(p),
            None => sayzen_skills::models::resolve(sayzen_skills::models::SMOLLM2.name)
                .map_err(|e| anyhow!("{e}"))?
                .join("SmolLM2-135M-Instruct.Q4_1.gguf"),
        })
    }

    /// Loads the language model, runs the preamble, and returns it with the planner
    /// settings (which name the model by its content hash).
    pub fn load(&self) -> Result<(SharedScorer, PlannerConfig)> {
        let mut cfg = self.config()?;
        let path = self.model_path()?;
        let llm = Llm::load(&path).map_err(|e| anyhow!("{e}"))?;
        cfg.scoring.model = llm.name.clone();
        cfg.scoring.model_sha256 =
            sayzen_skills::models::sha256_file(&path).map_err(|e| anyhow!("{e}"))?;
        let scorer = StepScorer::new(llm, PREAMBLE).map_err(|e| anyhow!("{e}"))?;
        Ok((Arc::new(Mutex::new(scorer)), cfg))
    }
}

/// Checks an instruction from the command line.
fn check_text(instruction: &str) -> Result<&str> {
    sayzen_planner::prompt::check_instruction(instruction).map_err(usage)
}

fn check_predicates(success: &[String]) -> Result<()> {
    for p in success {
        Predicate::parse(p).map_err(|e| usage(format!("--success: {e}")))?;
    }
    Ok(())
}

/// Prints a plan's events as they come: each chosen step with its top candidates.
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
        } => {
            eprintln!(
                "step {}: {outcome:?}{}",
                index + 1,
                reason
                    .as_deref()
                    .map(|r| format!(" ({r})"))
                    .unwrap_or_default()
            )
        }
        PlanEventKind::PlanDone { state } => eprintln!("plan {}: {state:?}", ev.plan_id),
        PlanEventKind::StepStarted { .. } | PlanEventKind::PlanStarted { .. } => {}
    }
}

/// Starts sim, skills, planner and recorder in one process.
#[allow(clippy::too_many_arguments)]
async fn start_stack(
    z: &ZenohArgs,
    keys: &Keys,
    scene: &SceneSpec,
    speed: f64,
    source: SkillSource,
    planner: &PlannerArgs,
    record: Option<String>,
    command: &str,
) -> Result<(zenoh::Session, Stack)> {
    let (scorer, cfg) = planner.load()?;
    crate::cli::start_all_in_one(
        z,
        keys,
        scene,
        speed,
        source,
        record,
        command,
        Some((scorer, cfg)),
    )
    .await
}

pub async fn reset(session: &zenoh::Session, keys: &Keys, scene: &SceneSpec) -> Result<WorldState> {
    let spec = EpisodeSpec::request(Header::new("cli"), scene.clone());
    bus::request(session, &keys.sim_reset(), &spec, Duration::from_secs(5)).await
}

/// `sayzen run`.
#[allow(clippy::too_many_arguments)]
pub async fn run(
    z: &ZenohArgs,
    instruction: &str,
    scene: SceneSpec,
    success: &[String],
    planner: &PlannerArgs,
    source: SkillSource,
    record: Option<String>,
    speed: f64,
    viz: Option<String>,
    json: bool,
) -> Result<u8> {
    let text = check_text(instruction)?;
    check_predicates(success)?;
    crate::cli::check_speed(speed)?;
    planner.config()?;
    sayzen_sim::scene::layout(&scene).map_err(|e| usage(format!("--scene: {e}")))?;
    let keys = z.keys().map_err(|e| usage(e.to_string()))?;
    let (session, stack) = start_stack(
        z,
        &keys,
        &scene,
        speed,
        source,
        planner,
        record,
        &format!("run {instruction:?}"),
    )
    .await?;
    let outcome = async {
        let _viz = match &viz {
            Some(addr) => Some(crate::foxglove_ws::serve(&session, &keys, addr).await?),
            None => None,
        };
        reset(&session, &keys, &scene).await?;
        eprintln!("scene: {}", scene.objects.join(", "));
        let mut print = |ev: &PlanEvent| {
            if !json {
                print_event(ev)
            }
        };
        let status =
            client::instruct_and_follow(&session, &keys, text, success, &mut print).await?;
        let state: WorldState =
            bus::get(&session, &keys.sim_state(), Duration::from_secs(5)).await?;
        anyhow::Ok((status, state))
    }
    .await;
    let rec = stack.stop().await?;
    let _ = session.close().await;
    let (status, state) = outcome?;
    let succeeded = status.state == PlanState::Succeeded;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "instruction": instruction,
                "scene": scene,
                "success": success,
                "plan": status,
                "held": state.held,
                "recording": rec.as_ref().map(|s| s.path.clone()),
            })
        );
    } else {
        println!("plan {}: {:?}", status.plan_id, status.state);
        for (i, s) in status.steps.iter().enumerate() {
            println!("  {}. {} ({:?})", i + 1, s.text, s.outcome);
        }
        if let Some(s) = &rec {
            println!("recording: {}", s.path);
        }
    }
    Ok(if succeeded { EXIT_OK } else { EXIT_FAILED })
}

/// `sayzen eval`.
#[allow(clippy::too_many_arguments)]
pub async fn eval(
    z: &ZenohArgs,
    suite_path: &str,
    seed: u64,
    planner: &PlannerArgs,
    source: SkillSource,
    speed: f64,
    out: Option<&str>,
    record: Option<String>,
    workers: usize,
    json: bool,
) -> Result<u8> {
    let episodes = suite::load(suite_path).map_err(|e| usage(e.to_string()))?;
    crate::cli::check_speed(speed)?;
    planner.config()?;
    let scene_of = |ep: &suite::Episode| SceneSpec {
        seed: ep.scene.seed.wrapping_add(seed),
        ..ep.scene.clone()
    };
    for ep in &episodes {
        sayzen_sim::scene::layout(&scene_of(ep))
            .map_err(|e| usage(format!("{suite_path}: episode {}: {e}", ep.id)))?;
    }
    let keys = z.keys().map_err(|e| usage(e.to_string()))?;
    let (scorer, cfg) = planner.load()?;
    let model = cfg.scoring.model.clone();
    let outcome = if workers > 0 {
        crate::eval_workers::run(z, &episodes, &scene_of, &scorer, &cfg, workers).await
    } else {
        serial(
            z, &keys, &episodes, &scene_of, speed, source, record, suite_path, scorer, &cfg,
        )
        .await
    };
    let results = outcome?;
    let overall = suite::summarise(&results);
    let per_category = suite::by_category(&results);
    let categories: serde_json::Map<String, serde_json::Value> = per_category
        .iter()
        .map(|(c, s)| (c.clone(), serde_json::to_value(s).unwrap_or_default()))
        .collect();
    let mode = if cfg.affordances {
        "llm × affordance"
    } else {
        "llm only"
    };
    let report = serde_json::json!({
        "suite": suite_path,
        "model": model,
        "mode": mode,
        "normalise": planner.normalise,
        "lookahead": cfg.lookahead.is_some(),
        "seed": seed,
        "overall": overall,
        "categories": categories,
        "episodes": results,
    });
    let md = suite::markdown(&results);
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)?;
        let dir = std::path::Path::new(dir);
        std::fs::write(
            dir.join("eval.json"),
            serde_json::to_string_pretty(&report)?,
        )?;
        std::fs::write(
            dir.join("eval.md"),
            format!(
                "{suite_path}, {model}, {mode}, normalise {}\n\n{md}",
                planner.normalise
            ),
        )?;
        let rate = |f: fn(&suite::Summary) -> f64| per_category.iter().map(|(_, s)| f(s)).collect();
        sayzen_skills::plot::write_bars_png(
            &dir.join("eval.png"),
            per_category.len(),
            &[
                ([60, 110, 200], rate(|s| s.planning_success)),
                ([230, 140, 40], rate(|s| s.execution_success)),
            ],
        )?;
    }
    if json {
        println!("{report}");
    } else {
        println!("{md}");
    }
    Ok(EXIT_OK)
}

/// Judges an episode whose plan ended with `status` on the world as it is now, and
/// prints its line.
pub async fn judge(
    session: &zenoh::Session,
    keys: &Keys,
    ep: &suite::Episode,
    status: &sayzen_schemas::PlanStatus,
    started: Instant,
) -> Result<suite::EpisodeResult> {
    let world: WorldState = bus::get(session, &keys.sim_state(), Duration::from_secs(5)).await?;
    let r = ep.judge(status, &world, started.elapsed().as_secs_f64());
    print_result(&r);
    Ok(r)
}

/// One episode's line on stderr.
fn print_result(r: &suite::EpisodeResult) {
    eprintln!(
        "{:<24} plan {:<5} exec {:<5} {:>5.1} s  {} — {}",
        r.id,
        r.planning_success,
        r.execution_success,
        r.seconds,
        r.planned.join(", "),
        r.end
    );
}

/// The suite on one all-in-one stack of this process, one episode after another.
#[allow(clippy::too_many_arguments)]
async fn serial(
    z: &ZenohArgs,
    keys: &Keys,
    episodes: &[suite::Episode],
    scene_of: &(dyn Fn(&suite::Episode) -> SceneSpec + Sync),
    speed: f64,
    source: SkillSource,
    record: Option<String>,
    suite_path: &str,
    scorer: SharedScorer,
    cfg: &PlannerConfig,
) -> Result<Vec<suite::EpisodeResult>> {
    let (session, stack) = crate::cli::start_all_in_one(
        z,
        keys,
        &scene_of(&episodes[0]),
        speed,
        source,
        record,
        &format!("eval {suite_path}"),
        Some((scorer, cfg.clone())),
    )
    .await?;
    let outcome = async {
        let mut results = Vec::new();
        for ep in episodes {
            reset(&session, keys, &scene_of(ep)).await?;
            let t = Instant::now();
            let status = client::instruct_and_follow(
                &session,
                keys,
                &ep.instruction,
                &ep.success,
                &mut |_| {},
            )
            .await?;
            results.push(judge(&session, keys, ep, &status, t).await?);
        }
        anyhow::Ok(results)
    }
    .await;
    stack.stop().await?;
    let _ = session.close().await;
    outcome
}

/// `sayzen planner`: the planner actor alone.
pub async fn planner(z: &ZenohArgs, planner: &PlannerArgs) -> Result<u8> {
    let (scorer, mut cfg) = planner.load()?;
    if planner.state.is_none() {
        let base = std::env::var_os("XDG_STATE_HOME")
            .map(std::path::PathBuf::from)
            .or_else(|| {
                std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".local/state"))
            })
            .unwrap_or_else(|| std::path::PathBuf::from("."));
        cfg.state = Some(
            base.join("sayzen")
                .join(format!("planner-{}.jsonl", z.robot)),
        );
    }
    crate::cli::serve(
        z,
        Role::Member,
        StackConfig {
            planner: Some((scorer, cfg)),
            ..Default::default()
        },
    )
    .await
}

/// `sayzen instruct`.
pub async fn instruct(
    z: &ZenohArgs,
    instruction: &str,
    success: &[String],
    wait: bool,
    json: bool,
) -> Result<u8> {
    let text = check_text(instruction)?;
    check_predicates(success)?;
    let keys = z.keys().map_err(|e| usage(e.to_string()))?;
    let session = z.open(Role::Client).await?;
    let r = async {
        if wait {
            let mut print = |ev: &PlanEvent| {
                if !json {
                    print_event(ev)
                }
            };
            let s = client::instruct_and_follow(&session, &keys, text, success, &mut print).await?;
            let code = if s.state == PlanState::Succeeded {
                EXIT_OK
            } else {
                EXIT_FAILED
            };
            if json {
                println!("{}", serde_json::to_string(&s)?);
            } else {
                println!("plan {}: {:?}", s.plan_id, s.state);
            }
            anyhow::Ok(code)
        } else {
            let id = client::instruct(&session, &keys, text, success).await?;
            if json {
                println!("{}", serde_json::json!({ "plan_id": id }));
            } else {
                println!("{id}");
            }
            Ok(EXIT_OK)
        }
    }
    .await;
    let _ = session.close().await;
    r
}

/// `sayzen status`.
pub async fn status(z: &ZenohArgs, plan: Option<&str>, json: bool) -> Result<u8> {
    let keys = z.keys().map_err(|e| usage(e.to_string()))?;
    if let Some(p) = plan {
        sayzen_schemas::keys::check_chunk(p).map_err(|e| usage(format!("plan id: {e}")))?;
    }
    let session = z.open(Role::Client).await?;
    let r = async {
        let plans = match plan {
            Some(p) => vec![client::status(&session, &keys, p).await.map_err(|e| {
                if e.to_string().contains("(unknown_plan)") {
                    usage(e.to_string())
                } else {
                    e
                }
            })?],
            None => client::list(&session, &keys).await?,
        };
        if json {
            if plan.is_some() {
                println!("{}", serde_json::to_string(&plans[0])?);
            } else {
                println!("{}", serde_json::json!({ "plans": plans }));
            }
        } else if plans.is_empty() {
            println!("no plans");
        } else {
            for s in &plans {
                println!("{}  {:?}  {}", s.plan_id, s.state, s.instruction);
                if plan.is_some() {
                    for (i, st) in s.steps.iter().enumerate() {
                        println!("  {}. {} ({:?})", i + 1, st.text, st.outcome);
                    }
                }
            }
        }
        anyhow::Ok(EXIT_OK)
    }
    .await;
    let _ = session.close().await;
    r
}

/// `sayzen cancel`.
pub async fn cancel(z: &ZenohArgs, plan: &str) -> Result<u8> {
    let keys = z.keys().map_err(|e| usage(e.to_string()))?;
    sayzen_schemas::keys::check_chunk(plan).map_err(|e| usage(format!("plan id: {e}")))?;
    let session = z.open(Role::Client).await?;
    let r = client::cancel(&session, &keys, plan).await;
    let _ = session.close().await;
    r.map_err(|e| {
        if e.to_string().contains("(unknown_plan)") {
            usage(e.to_string())
        } else {
            e
        }
    })?;
    println!("cancelled {plan}");
    Ok(EXIT_OK)
}
