//! Teaching the planner (issue 17) with the real SmolLM2 and real generated plans: the
//! training forward computes what the scoring forward computes, a few steps make the
//! plan-token loss fall, and the same seed gives the same adapter.
use std::collections::BTreeSet;

use sayzen::cmd::PlannerArgs;
use sayzen_planner::corpus::{generate, CorpusConfig, Split};
use sayzen_planner::llm::Llm;
use sayzen_planner::prompt::Format;
use sayzen_planner::tune::{self, Attention, TuneConfig};

fn model() -> Llm {
    let path = PlannerArgs::default().model_path().expect("SmolLM2");
    Llm::load(&path).expect("load")
}

fn corpus(n: usize, seed: u64) -> Vec<sayzen_planner::corpus::Example> {
    generate(
        &CorpusConfig {
            seed,
            examples: n,
            split: Split::Train,
        },
        &BTreeSet::new(),
    )
}

#[test]
fn the_training_forward_scores_as_the_planner_does() {
    let mut llm = model();
    let ex = &corpus(3, 11)[2];
    let seq = tune::sequence(&llm, Format::Scene, ex).expect("tokens");
    let targets = seq.tokens.len() - seq.first_target;
    let loss = tune::mean_loss(
        &llm,
        Format::Scene,
        std::slice::from_ref(&seq),
        640,
        Attention::Blocks,
    )
    .expect("loss");
    // The planner's way: the preamble primed, the prompt, the plan as one continuation.
    let head = llm.tokenize(Format::Scene.preamble()).expect("tokens");
    let base = llm.prime(&head).expect("prime");
    let prompt = &seq.tokens[..seq.first_target];
    let plan = seq.tokens[seq.first_target..].to_vec();
    let lp = llm.score_after(&base, prompt, &[plan]).expect("score")[0].logprob;
    let ours = -loss * targets as f64;
    assert!(
        (ours - lp).abs() < 1e-3 * lp.abs().max(1.0),
        "training forward {ours} vs scoring forward {lp}"
    );
}

#[test]
fn packed_sequences_score_as_they_do_alone_block_by_block_or_dense() {
    let llm = model();
    let seqs: Vec<_> = corpus(5, 12)
        .iter()
        .map(|e| tune::sequence(&llm, Format::Scene, e).expect("tokens"))
        .collect();
    // All five in one batch, each sequence alone (a batch of one), and the dense
    // reference: the same mean over the plan tokens.
    let loss = |tokens, attention| {
        tune::mean_loss(&llm, Format::Scene, &seqs, tokens, attention).expect("loss")
    };
    let together = loss(10_000, Attention::Blocks);
    let alone = loss(1, Attention::Blocks);
    let dense = loss(10_000, Attention::Dense);
    assert!(
        together > 0.1,
        "a base model's plan loss, not zero: {together}"
    );
    assert!(
        (together - alone).abs() < 1e-4,
        "{together} packed vs {alone} alone"
    );
    assert!(
        (together - dense).abs() < 1e-4,
        "{together} blocks vs {dense} dense"
    );
}

#[test]
fn a_few_steps_lower_the_loss_and_the_seed_fixes_the_adapter() {
    let mut llm = model();
    let seqs: Vec<_> = corpus(16, 5)
        .iter()
        .map(|e| tune::sequence(&llm, Format::Scene, e).expect("tokens"))
        .collect();
    let cfg = TuneConfig {
        steps: 4,
        warmup: 1,
        layers: 2,
        batch_tokens: 400,
        seed: 9,
        ..Default::default()
    };
    let mut losses = Vec::new();
    let a = tune::train(&llm, &seqs, Format::Scene, &cfg, &mut |s| {
        losses.push(s.loss)
    })
    .expect("train");
    assert_eq!(losses.len(), 4);
    assert!(
        losses.iter().all(|l| l.is_finite() && *l > 0.0),
        "{losses:?}"
    );
    let b = tune::train(&llm, &seqs, Format::Scene, &cfg, &mut |_| {}).expect("train");
    assert_eq!(a.layers.len(), 2);
    assert_eq!(
        a.fingerprint().expect("values"),
        b.fingerprint().expect("values"),
        "the same seed gave another adapter"
    );
    let before = tune::mean_loss(&llm, Format::Scene, &seqs, 400, Attention::Blocks).expect("loss");
    llm.apply_adapter(&a).expect("merge");
    let after = tune::mean_loss(&llm, Format::Scene, &seqs, 400, Attention::Blocks).expect("loss");
    assert!(after < before, "loss {before} → {after}");
}
