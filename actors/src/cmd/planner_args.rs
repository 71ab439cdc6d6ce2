//! The planner's flags, shared by `run`, `eval`, `verify` and `planner`, and loading
//! the language model they name.

use std::sync::{Arc, Mutex};

use anyhow::{anyhow, Result};
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::lookahead::LookaheadConfig;
use sayzen_planner::plan_loop::PlanConfig;
use sayzen_planner::prompt::PREAMBLE;
use sayzen_planner::select::{Choose, Normalise, SelectConfig};
use sayzen_schemas::ScoringInfo;

use super::exit::usage;
use crate::planner_actor::{PlannerConfig, SharedScorer};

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
        let plan = PlanConfig {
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
        };
        Ok(PlannerConfig {
            plan,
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
        cfg.plan.scoring.model = llm.name.clone();
        cfg.plan.scoring.model_sha256 =
            sayzen_skills::models::sha256_file(&path).map_err(|e| anyhow!("{e}"))?;
        let scorer = StepScorer::new(llm, PREAMBLE).map_err(|e| anyhow!("{e}"))?;
        Ok((Arc::new(Mutex::new(scorer)), cfg))
    }
}
