//! Gemma 3 270M (issue 34): its tokenizer gives llama.cpp's ids, the forward is one
//! computation whichever way it runs (a causal chain, a tree after a cache, the training
//! forward), also past the local layers' 512-position window.
use sayzen::cmd::PlannerArgs;
use sayzen_planner::corpus::{generate, CorpusConfig, Split};
use sayzen_planner::kernels::Kernel;
use sayzen_planner::llm::Llm;
use sayzen_planner::prompt::Format;
use sayzen_planner::tune::{self, Attention};

fn gemma() -> Llm {
    let args = PlannerArgs {
        llm: Some("gemma".into()),
        ..Default::default()
    };
    Llm::load(&args.model_path().expect("Gemma 3")).expect("load")
}

#[test]
fn gemma_tokenizes_as_llama_cpp_and_runs_one_forward_every_way() {
    let mut llm = gemma();
    // llama.cpp's ids (llama-cpp-python 0.3.38, `tokenize(add_bos=True, special=True)`):
    // a double space and a newline are tokens of their own, "GREY" splits.
    let text =
        "Put the GREY block  in the colour-matching bowl, please!\nRobot: 1. pick up the red block";
    assert_eq!(
        llm.tokenize_start(text).expect("tokens"),
        [
            2, 25240, 506, 92179, 236874, 3355, 138, 495, 506, 10348, 236772, 76353, 13392, 236764,
            5091, 236888, 107, 61579, 236787, 236743, 236770, 236761, 4351, 872, 506, 2604, 3355
        ]
    );
    assert_eq!(
        llm.tokenize("café 42 ≤ 45\t<start_of_turn>")
            .expect("tokens"),
        [123125, 236859, 236743, 236812, 236778, 38010, 236743, 236812, 236810, 255968, 105]
    );
    assert_eq!(
        llm.detokenize(&llm.tokenize(text).expect("tokens"))
            .expect("text"),
        text
    );
    // Its weights are of types the integer kernels do not read: f32, and why.
    assert_eq!(llm.set_kernel(Kernel::from_env()), Kernel::F32);
    if Kernel::from_env().is_int8() {
        assert!(llm.kernel_note().is_some_and(|n| n.contains("Gemma")));
    }

    // Past the window: a chain of 530 tokens, then two continuations. The causal chain
    // (`extend`, one token's distribution) and the tree after the cache must agree.
    let long: String = (0..60)
        .map(|i| format!("step {i}: pick up the red block. "))
        .collect();
    let mut chain = llm.tokenize_start(&long).expect("tokens");
    chain.truncate(530);
    let base = llm.prime(&chain[..520]).expect("prime");
    let tail = chain[520..].to_vec();
    let cands = vec![vec![3355u32, 506], vec![3028u32]];
    let tree = llm.score_after(&base, &tail, &cands).expect("tree");
    let state = llm.extend(&base, &tail).expect("extend");
    let seq = llm.score_sequential(&state, &cands).expect("sequential");
    for (a, b) in tree.iter().zip(&seq) {
        assert!(
            (a.logprob - b.logprob).abs() < 1e-3,
            "tree {} vs chain {}",
            a.logprob,
            b.logprob
        );
    }
    // One forward from the start gives the same as the cache and the tree.
    let whole: Vec<u32> = chain.iter().copied().chain([3028]).collect();
    let lps = llm.token_logprobs(&whole).expect("forward");
    let last = *lps.last().expect("a token") as f64;
    assert!(
        (last - tree[1].logprob).abs() < 1e-3,
        "{last} vs {}",
        tree[1].logprob
    );

    // The training forward is the scoring forward.
    let ex = &generate(
        &CorpusConfig {
            seed: 11,
            examples: 3,
            split: Split::Train,
        },
        &Default::default(),
    )[2];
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
    let head = llm
        .tokenize_start(Format::Scene.preamble())
        .expect("tokens");
    let base = llm.prime(&head).expect("prime");
    let plan = seq.tokens[seq.first_target..].to_vec();
    let lp = llm
        .score_after(&base, &seq.tokens[..seq.first_target], &[plan])
        .expect("score")[0]
        .logprob;
    let ours = -loss * targets as f64;
    assert!(
        (ours - lp).abs() < 1e-3 * lp.abs().max(1.0),
        "training forward {ours} vs scoring forward {lp}"
    );
}
