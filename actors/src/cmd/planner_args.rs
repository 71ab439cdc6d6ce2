//! The planner's flags, shared by `run`, `eval`, `verify` and `planner`, and loading
//! the language model they name.

use std::sync::{Arc, Mutex};

use anyhow::{anyhow, Result};
use sayzen_planner::conformal::Calibration;
use sayzen_planner::kernels::Kernel;
use sayzen_planner::llm::{Llm, StepScorer};
use sayzen_planner::lookahead::LookaheadConfig;
use sayzen_planner::plan_loop::PlanConfig;
use sayzen_planner::prompt::Format;
use sayzen_planner::select::{Choose, Normalise, SelectConfig};
use sayzen_planner::tune::Adapter;
use sayzen_schemas::ScoringInfo;

use super::exit::usage;
use crate::planner_actor::{PlannerConfig, SharedScorer};

/// The shipped planner adapter's file name, in the models folder (SmolLM2's).
pub const PLANNER_ADAPTER: &str = "planner-smollm2-lora.safetensors";

/// The file name of the adapter for the model whose file is `model` with sha256 `sha`,
/// in the models folder: SmolLM2's and Gemma 3's by name, any other model's after its
/// file's stem.
pub fn adapter_file_name(sha: &str, model: &str) -> String {
    use sayzen_skills::models::{GEMMA3, SMOLLM2};
    if SMOLLM2.files.iter().any(|f| f.sha256 == sha) {
        return PLANNER_ADAPTER.into();
    }
    if GEMMA3.files.iter().any(|f| f.sha256 == sha) {
        return "planner-gemma3-lora.safetensors".into();
    }
    let stem: String = model
        .trim_end_matches(".gguf")
        .chars()
        .map(|c| match c.is_ascii_alphanumeric() {
            true => c.to_ascii_lowercase(),
            false => '-',
        })
        .collect();
    format!("planner-{stem}-lora.safetensors")
}

/// The planner's flags, shared by `run`, `eval` and `planner`.
#[derive(clap::Args, Clone, Debug)]
pub struct PlannerArgs {
    /// The language model, a llama or Gemma 3 GGUF (default: SmolLM2-135M-Instruct,
    /// fetched; `gemma`: Gemma 3 270M, fetched).
    #[arg(long)]
    pub llm: Option<String>,
    /// The adapter merged into the language model (a file written by `sayzen train
    /// --planner`), or `none` for the base model with the few-shot prompt (default: the
    /// shipped one for the model, `models/planner-smollm2-lora.safetensors` or
    /// `models/planner-gemma3-lora.safetensors`, when it was trained on this model).
    #[arg(long)]
    pub llm_adapter: Option<String>,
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
    /// No calibrated prediction sets: never ask which option is meant, and refuse only
    /// on the look-ahead's other signals (default: the sets of the calibration beside
    /// the adapter, `<adapter>.conformal.json`, when it was made for that adapter).
    #[arg(long)]
    pub no_ask: bool,
    /// Keep the plans in this file across restarts (`sayzen planner`'s default:
    /// `~/.local/state/sayzen/planner-<robot>.jsonl`; `none`: in memory only).
    #[arg(long)]
    pub state: Option<String>,
    /// The products to run the model with, where not the fastest this CPU has
    /// (`SAYZEN_KERNEL`'s): `verify` runs those a recording names.
    #[arg(skip)]
    pub kernel: Option<Kernel>,
}

impl Default for PlannerArgs {
    /// The flags' own defaults.
    fn default() -> Self {
        PlannerArgs {
            llm: None,
            llm_adapter: None,
            normalise: "trie".into(),
            choose: "descend".into(),
            retries: SelectConfig::default().retries,
            llm_only: false,
            no_lookahead: false,
            no_ask: false,
            state: None,
            kernel: None,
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
        use sayzen_skills::models::{resolve, GEMMA3, SMOLLM2};
        let cached = |pkg: &sayzen_skills::models::ModelPackage| -> Result<std::path::PathBuf> {
            Ok(resolve(pkg.name)
                .map_err(anyhow::Error::from)?
                .join(pkg.files[0].name))
        };
        match self.llm.as_deref() {
            None | Some("smollm2") => cached(&SMOLLM2),
            Some("gemma") => cached(&GEMMA3),
            Some(p) => Ok(std::path::PathBuf::from(p)),
        }
    }

    /// Loads the language model, runs the preamble, and returns it with the planner
    /// settings (which name the model by its content hash).
    pub fn load(&self) -> Result<(SharedScorer, PlannerConfig)> {
        let mut cfg = self.config()?;
        let path = self.model_path()?;
        let mut llm = Llm::load(&path).map_err(anyhow::Error::from)?;
        if let Some(k) = self.kernel {
            llm.set_kernel(k);
        }
        if let Some(why) = llm.kernel_note() {
            tracing::warn!("the language model runs f32 products: {why}");
        }
        cfg.plan.scoring.kernel = llm.kernel().name().to_string();
        let sha = sayzen_skills::models::sha256_file(&path).map_err(anyhow::Error::from)?;
        cfg.plan.scoring.model = llm.name.clone();
        cfg.plan.scoring.model_sha256 = sha.clone();
        let mut format = Format::FewShot;
        if let Some((file, adapter)) = self.adapter(&sha)? {
            llm.apply_adapter(&adapter).map_err(anyhow::Error::from)?;
            format = Format::parse(&adapter.format).ok_or_else(|| {
                anyhow!(
                    "{}: unknown prompt format `{}`",
                    file.display(),
                    adapter.format
                )
            })?;
            cfg.plan.scoring.adapter = file
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            cfg.plan.scoring.adapter_sha256 =
                sayzen_skills::models::sha256_file(&file).map_err(anyhow::Error::from)?;
        }
        cfg.plan.scoring.format = format.name().into();
        let qhat = match self.no_ask {
            true => None,
            false => self.calibration(&cfg.plan.scoring)?,
        };
        if let Some(la) = cfg.plan.lookahead.as_mut() {
            *la = la.clone().for_format(format);
            la.qhat = qhat;
        }
        cfg.plan.scoring.conformal_qhat = qhat.filter(|_| cfg.plan.lookahead.is_some());
        let scorer = StepScorer::new(llm, format).map_err(anyhow::Error::from)?;
        Ok((Arc::new(Mutex::new(scorer)), cfg))
    }

    /// The calibrated `q̂` for the adapter `scoring` names: from the file beside it
    /// (`<adapter>.conformal.json`), when it was made for that adapter and
    /// normalisation; `None` (no asking) without one.
    fn calibration(&self, scoring: &ScoringInfo) -> Result<Option<f64>> {
        if scoring.adapter.is_empty() {
            return Ok(None);
        }
        let adapter = match self.llm_adapter.as_deref() {
            Some(f) => std::path::PathBuf::from(f),
            None => super::common::policy_dir(None)
                .join(adapter_file_name(&scoring.model_sha256, &scoring.model)),
        };
        let file = adapter.with_extension("conformal.json");
        if !file.exists() {
            tracing::info!(
                "no calibration at {}: the planner does not ask",
                file.display()
            );
            return Ok(None);
        }
        let cal = Calibration::load(&file).map_err(anyhow::Error::from)?;
        if cal.adapter_sha256 != scoring.adapter_sha256 || cal.normalise != scoring.normalise {
            tracing::warn!(
                "{} was calibrated for another adapter or normalisation: the planner does not ask",
                file.display()
            );
            return Ok(None);
        }
        Ok(Some(cal.qhat))
    }

    /// The adapter these flags name, read, for the model whose file has sha256
    /// `model_sha`: `--llm-adapter FILE` must fit it; the shipped one is used only when
    /// it does (else the base model, saying why).
    pub fn adapter(&self, model_sha: &str) -> Result<Option<(std::path::PathBuf, Adapter)>> {
        let (file, explicit) = match self.llm_adapter.as_deref() {
            Some("none") => return Ok(None),
            Some(p) => (std::path::PathBuf::from(p), true),
            None => {
                let name = self.model_path()?;
                let name = name.file_name().unwrap_or_default().to_string_lossy();
                let f = super::common::policy_dir(None).join(adapter_file_name(model_sha, &name));
                if !f.exists() {
                    tracing::warn!(
                        "no planner adapter at {} (train one with `sayzen train --planner`): the base model plans with the few-shot prompt",
                        f.display()
                    );
                    return Ok(None);
                }
                (f, false)
            }
        };
        let adapter = Adapter::load(&file).map_err(anyhow::Error::from)?;
        if adapter.base_sha256 != model_sha {
            let why = format!(
                "{} was trained on a model with sha256 {}, not this one ({model_sha})",
                file.display(),
                adapter.base_sha256
            );
            if explicit {
                return Err(usage(format!("--llm-adapter: {why}")));
            }
            tracing::warn!("{why}: the base model plans with the few-shot prompt");
            return Ok(None);
        }
        Ok(Some((file, adapter)))
    }
}
