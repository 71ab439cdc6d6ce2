//! `sayzen eval`: a suite of episodes, each a fresh scene and an instruction; planning
//! and execution success, refusals, steps and time per category.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use sayzen_planner::suite;
use sayzen_schemas::{Keys, SceneSpec};

use super::common::{judge, keys_of, reset, skill_source, ClockArgs, HostStack};
use super::exit::{usage, EXIT_OK};
use super::planner_args::PlannerArgs;
use crate::client;
use crate::net::ZenohArgs;
use crate::planner_actor::{PlannerConfig, SharedScorer};
use crate::stack::SkillSource;

/// The wall clock's speed when `--wall-clock` comes without `--speed`.
const WALL_SPEED: f64 = 5.0;

/// `sayzen eval --suite FILE.jsonl`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The suite file.
    #[arg(long)]
    suite: String,
    /// Added to every episode's scene seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    planner: PlannerArgs,
    /// Use the scripted experts as skills instead of the learned policies.
    #[arg(long)]
    experts: bool,
    #[command(flatten)]
    clock: ClockArgs,
    /// Folder to write eval.json, eval.md and eval.png into.
    #[arg(long)]
    out: Option<String>,
    /// Record the whole suite to this MCAP file (for `sayzen verify`).
    #[arg(long)]
    record: Option<String>,
    /// Spread the episodes over this many sim + skills stacks found over zenoh (each
    /// under its own `--robot` name, on any host) instead of one in this process.
    #[arg(long, default_value_t = 0)]
    workers: usize,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl EvalArgs {
    fn scene_of(&self, ep: &suite::Episode) -> SceneSpec {
        SceneSpec {
            seed: ep.scene.seed.wrapping_add(self.seed),
            ..ep.scene.clone()
        }
    }

    /// Runs the suite and reports.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let episodes = suite::load(&self.suite).map_err(|e| usage(e.to_string()))?;
        self.clock.clock(WALL_SPEED)?;
        self.planner.config()?;
        for ep in &episodes {
            sayzen_sim::scene::layout(&self.scene_of(ep))
                .map_err(|e| usage(format!("{}: episode {}: {e}", self.suite, ep.id)))?;
        }
        let keys = keys_of(z)?;
        let (scorer, cfg) = self.planner.load()?;
        let scene_of = |ep: &suite::Episode| self.scene_of(ep);
        let results = if self.workers > 0 {
            super::eval_workers::run(z, &episodes, &scene_of, &scorer, &cfg.plan, self.workers)
                .await?
        } else {
            let source = skill_source(self.experts, None);
            self.serial(z, &keys, &episodes, source, scorer, &cfg)
                .await?
        };
        let report = self.report(&cfg, &results);
        let md = suite::markdown(&results);
        if let Some(dir) = &self.out {
            self.write(Path::new(dir), &cfg, &report, &md, &results)?;
        }
        if self.json {
            println!("{report}");
        } else {
            println!("{md}");
        }
        Ok(EXIT_OK)
    }

    fn report(&self, cfg: &PlannerConfig, results: &[suite::EpisodeResult]) -> serde_json::Value {
        let categories: serde_json::Map<String, serde_json::Value> = suite::by_category(results)
            .iter()
            .map(|(c, s)| (c.clone(), serde_json::to_value(s).unwrap_or_default()))
            .collect();
        serde_json::json!({
            "suite": self.suite,
            "model": cfg.plan.scoring.model,
            "kernel": cfg.plan.scoring.kernel,
            "mode": mode(cfg),
            "normalise": self.planner.normalise,
            "lookahead": cfg.plan.lookahead.is_some(),
            "seed": self.seed,
            "overall": suite::summarise(results),
            "categories": categories,
            "episodes": results,
        })
    }

    /// `eval.json`, `eval.md` and `eval.png` in `dir`.
    fn write(
        &self,
        dir: &Path,
        cfg: &PlannerConfig,
        report: &serde_json::Value,
        md: &str,
        results: &[suite::EpisodeResult],
    ) -> Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("eval.json"), serde_json::to_string_pretty(report)?)?;
        let title = format!(
            "{}, {}, {}, normalise {}",
            self.suite,
            cfg.plan.scoring.model,
            mode(cfg),
            self.planner.normalise
        );
        std::fs::write(dir.join("eval.md"), format!("{title}\n\n{md}"))?;
        let per_category = suite::by_category(results);
        let rate = |f: fn(&suite::Summary) -> f64| per_category.iter().map(|(_, s)| f(s)).collect();
        sayzen_skills::plot::write_bars_png(
            &dir.join("eval.png"),
            per_category.len(),
            &[
                ([60, 110, 200], rate(|s| s.planning_success)),
                ([230, 140, 40], rate(|s| s.execution_success)),
            ],
        )?;
        Ok(())
    }

    /// The suite on one all-in-one stack of this process, one episode after another.
    async fn serial(
        &self,
        z: &ZenohArgs,
        keys: &Keys,
        episodes: &[suite::Episode],
        source: SkillSource,
        scorer: SharedScorer,
        cfg: &PlannerConfig,
    ) -> Result<Vec<suite::EpisodeResult>> {
        let host = HostStack {
            scene: self.scene_of(&episodes[0]),
            clock: self.clock.clock(WALL_SPEED)?,
            source,
            record: self.record.clone(),
            command: format!("eval {}", self.suite),
            planner: Some((scorer, cfg.clone())),
        };
        let (session, stack) = host.start(z, keys).await?;
        let outcome = async {
            let mut results = Vec::new();
            for ep in episodes {
                reset(&session, keys, &self.scene_of(ep)).await?;
                let t = Instant::now();
                // The user who gave the instruction answers its questions.
                let asked = std::sync::atomic::AtomicBool::new(false);
                let mut user = client::Answerer::With(Box::new(|history, options| {
                    asked.store(true, std::sync::atomic::Ordering::Relaxed);
                    ep.answer_for(history, options)
                }));
                let status = client::instruct_and_follow(
                    &session,
                    keys,
                    &ep.instruction,
                    &ep.success,
                    &mut |_| {},
                    &mut user,
                )
                .await?;
                drop(user);
                let asked = asked.into_inner();
                results.push(judge(&session, keys, ep, &status, t, asked).await?);
            }
            anyhow::Ok(results)
        }
        .await;
        stack.stop().await?;
        let _ = session.close().await;
        outcome
    }
}

fn mode(cfg: &PlannerConfig) -> &'static str {
    if cfg.plan.affordances {
        "llm × affordance"
    } else {
        "llm only"
    }
}
