//! `sayzen train --planner`: a low-rank adapter for the planner's language model,
//! trained on generated plans (`sayzen_planner::corpus`, `sayzen_planner::tune`), with
//! its loss plot and report beside it.

use std::collections::BTreeSet;
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Result};
use sayzen_planner::corpus::{self, CorpusConfig, Example, Split};
use sayzen_planner::llm::Llm;
use sayzen_planner::prompt::Format;
use sayzen_planner::tune::{self, Sequence, TuneConfig};
use sayzen_skills::plot::{self, Series};

use super::exit::usage;
use super::planner_args::{adapter_file_name, PlannerArgs};
use super::progress::Progress;

/// What `sayzen train --planner` was asked for.
pub struct PlannerTrain<'a> {
    /// Generated training examples.
    pub examples: usize,
    /// The recipe's settings (steps, rank, layers, seed).
    pub tune: TuneConfig,
    /// The base model (`--llm`, else SmolLM2).
    pub llm: Option<String>,
    /// Folder to write into.
    pub out: &'a str,
}

/// Sentences never generated: every suite in the repository's `suites/` and the dev
/// suite beside the clone (`../shared/suites/`), when they are there.
fn excluded() -> Result<BTreeSet<String>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for dir in [root.join("suites"), root.join("../shared/suites")] {
        if let Ok(rd) = std::fs::read_dir(&dir) {
            files.extend(
                rd.flatten()
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "jsonl")),
            );
        }
    }
    files.sort();
    let paths: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    corpus::suite_sentences(&paths).map_err(anyhow::Error::from)
}

fn sequences(llm: &Llm, examples: &[Example]) -> Result<Vec<Sequence>> {
    examples
        .iter()
        .map(|e| tune::sequence(llm, Format::Scene, e).map_err(anyhow::Error::from))
        .collect()
}

/// Examples of `split` drawn with `seed`, none of `exclude`.
fn draw(seed: u64, examples: usize, split: Split, exclude: &BTreeSet<String>) -> Vec<Example> {
    corpus::generate(
        &CorpusConfig {
            seed,
            examples,
            split,
        },
        exclude,
    )
}

/// Trains, writes the adapter (`planner-smollm2-lora.safetensors` for SmolLM2,
/// `planner-gemma3-lora.safetensors` for Gemma 3), its report and loss plot.
pub fn run(t: PlannerTrain, json: bool) -> Result<u8> {
    if t.examples == 0 || t.tune.steps == 0 || t.tune.rank == 0 {
        return Err(usage("--examples, --steps and --rank must be at least 1"));
    }
    let started = Instant::now();
    let args = PlannerArgs {
        llm: t.llm.clone(),
        ..Default::default()
    };
    let path = args.model_path()?;
    let mut llm = Llm::load(&path).map_err(anyhow::Error::from)?;
    let sha = sayzen_skills::models::sha256_file(&path).map_err(anyhow::Error::from)?;
    let mut exclude = excluded()?;
    let train = draw(t.tune.seed, t.examples, Split::Train, &exclude);
    // Validation: other sentences from the training split's templates and lexicon;
    // held out: the held-out templates and lexicon entries.
    exclude.extend(train.iter().map(|e| corpus::normalise(&e.instruction)));
    let checks = (t.examples / 10).clamp(20, 100);
    let valid = draw(t.tune.seed + 1, checks, Split::Train, &exclude);
    let held = draw(t.tune.seed + 2, checks, Split::HeldOut, &exclude);
    let (train_s, valid_s, held_s) = (
        sequences(&llm, &train)?,
        sequences(&llm, &valid)?,
        sequences(&llm, &held)?,
    );
    let loss = |llm: &Llm, s: &[Sequence]| {
        tune::mean_loss(llm, Format::Scene, s, t.tune.batch_tokens, t.tune.attention)
            .map_err(anyhow::Error::from)
    };
    let before = (loss(&llm, &valid_s)?, loss(&llm, &held_s)?);
    let mut progress = Progress::new("planner".into());
    let mut curve: Vec<(usize, f64)> = Vec::new();
    let trained = Instant::now();
    let mut adapter = tune::train(&llm, &train_s, Format::Scene, &t.tune, &mut |s| {
        curve.push((s.step, s.loss));
        progress.update("training", s.step as u64, t.tune.steps as u64);
    })
    .map_err(|e| anyhow!("training the planner: {e}"))?;
    progress.finish();
    let train_seconds = trained.elapsed().as_secs_f64();
    adapter.base_sha256 = sha.clone();
    adapter
        .info
        .insert("examples".into(), t.examples.to_string());
    adapter
        .info
        .insert("layers".into(), t.tune.layers.to_string());
    llm.apply_adapter(&adapter).map_err(anyhow::Error::from)?;
    let after = (loss(&llm, &valid_s)?, loss(&llm, &held_s)?);
    std::fs::create_dir_all(t.out).map_err(|e| anyhow!("{}: {e}", t.out))?;
    let out = Path::new(t.out);
    let name = adapter_file_name(&sha, &llm.name);
    let file = out.join(&name);
    adapter.save(&file).map_err(anyhow::Error::from)?;
    let stem = name.trim_end_matches(".safetensors");
    write_plot(&out.join(format!("{stem}.loss.png")), &curve)?;
    let report = serde_json::json!({
        "base_model": llm.name,
        "base_sha256": sha,
        "format": Format::Scene.name(),
        "examples": t.examples,
        "steps": t.tune.steps,
        "rank": t.tune.rank,
        "alpha": t.tune.alpha,
        "layers": t.tune.layers,
        "lr": t.tune.lr,
        "batch_tokens": t.tune.batch_tokens,
        "seed": t.tune.seed,
        "parameters": adapter.parameters(),
        "fingerprint": adapter.fingerprint().map_err(anyhow::Error::from)?,
        "train_tokens": train_s.iter().map(|s| s.tokens.len()).sum::<usize>(),
        "loss": {
            "validation_before": before.0, "validation_after": after.0,
            "held_out_before": before.1, "held_out_after": after.1,
            "validation_examples": valid.len(), "held_out_examples": held.len(),
            "curve": curve,
        },
        "seconds": { "training": train_seconds, "total": started.elapsed().as_secs_f64() },
    });
    let report_path = out.join(format!("{stem}.report.json"));
    std::fs::write(&report_path, serde_json::to_string_pretty(&report)? + "\n")
        .map_err(|e| anyhow!("{}: {e}", report_path.display()))?;
    eprintln!(
        "planner adapter: {} examples, {} steps, {} parameters; plan-token loss {:.3} → {:.3} (validation), {:.3} → {:.3} (held out); {:.0} s training",
        t.examples, t.tune.steps, adapter.parameters(), before.0, after.0, before.1, after.1, train_seconds
    );
    if json {
        println!("{report}");
    } else {
        println!("wrote {}", file.display());
    }
    Ok(super::exit::EXIT_OK)
}

/// The loss per step (faint) and its mean over every 10 steps.
fn write_plot(png: &Path, curve: &[(usize, f64)]) -> Result<()> {
    let raw: Vec<(f64, f64)> = curve.iter().map(|&(s, l)| (s as f64, l)).collect();
    let mean: Vec<(f64, f64)> = curve
        .chunks(10)
        .map(|c| {
            let n = c.len() as f64;
            (
                c.iter().map(|p| p.0 as f64).sum::<f64>() / n,
                c.iter().map(|p| p.1).sum::<f64>() / n,
            )
        })
        .collect();
    let series = [
        Series {
            label: "plan-token loss",
            points: raw,
            rgb: [180, 180, 200],
        },
        Series {
            label: "mean of 10 steps",
            points: mean,
            rgb: [20, 20, 120],
        },
    ];
    plot::write_png(png, &series, None, false).map_err(|e| anyhow!("{}: {e}", png.display()))
}
