//! The planner adapter's training step with its attention computed block by block (the
//! default) and dense (the whole batch under its mask, the reference), taking turns in
//! one process on the same examples.
//!
//! `cargo run --release -p sayzen-planner --example tunebench -- MODEL.gguf [STEPS] [dense,blocks,…]`
//! (default 6 steps, `dense,blocks,dense,blocks`) prints each run's seconds a step (the
//! first step left out, it warms the allocator) and its losses. `sayzen train` keeps
//! freed memory for reuse; set `MALLOC_MMAP_THRESHOLD_=33554432
//! MALLOC_TRIM_THRESHOLD_=2147483647 MALLOC_TOP_PAD_=67108864` to measure the same.
use std::collections::BTreeSet;
use std::time::Instant;

use sayzen_planner::corpus::{self, CorpusConfig, Split};
use sayzen_planner::llm::Llm;
use sayzen_planner::prompt::Format;
use sayzen_planner::tune::{self, Attention, TuneConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .ok_or("usage: tunebench MODEL.gguf [STEPS] [dense,blocks,…]")?;
    let steps: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(6);
    let runs: Vec<Attention> = args
        .get(3)
        .map_or("dense,blocks,dense,blocks", |s| s.as_str())
        .split(',')
        .map(|x| match x {
            "dense" => Ok(Attention::Dense),
            "blocks" => Ok(Attention::Blocks),
            other => Err(format!("{other}: not dense or blocks")),
        })
        .collect::<Result<_, _>>()?;
    let llm = Llm::load(std::path::Path::new(path))?;
    let examples = corpus::generate(
        &CorpusConfig {
            seed: 0,
            examples: 400,
            split: Split::Train,
        },
        &BTreeSet::new(),
    );
    let seqs = examples
        .iter()
        .map(|e| tune::sequence(&llm, Format::Scene, e))
        .collect::<Result<Vec<_>, _>>()?;
    for attention in runs {
        let cfg = TuneConfig {
            steps,
            attention,
            ..Default::default()
        };
        let mut times = Vec::new();
        let mut losses = Vec::new();
        let mut last = Instant::now();
        tune::train(&llm, &seqs, Format::Scene, &cfg, &mut |s| {
            times.push(last.elapsed().as_secs_f64());
            losses.push(s.loss);
            last = Instant::now();
        })?;
        let timed = &times[1.min(times.len())..];
        let mean = timed.iter().sum::<f64>() / timed.len().max(1) as f64;
        let shown: Vec<String> = losses.iter().map(|l| format!("{l:.4}")).collect();
        println!(
            "{attention:?}: {mean:.3} s a step (mean of steps 2–{steps}); losses {}",
            shown.join(" ")
        );
    }
    Ok(())
}
