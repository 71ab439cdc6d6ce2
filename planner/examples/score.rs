//! One planning step's scoring, three ways, in one process, on the same GGUF: 50
//! candidates after the planner's preamble and a step prefix.
//! - batched: on the kept preamble cache, the step prefix and the candidates' trie as
//!   one tree-attention batch (what the planner does);
//! - sequential: the same trie, one forward per node, copying the cache at branches;
//! - naive: the whole prompt (preamble, prefix, candidate) re-run for every candidate.
//!
//! `cargo run --release -p sayzen-planner --example score -- MODEL.gguf [REPS]`
//! prints p50 per method, the largest log-prob difference between them, prefill tokens/s,
//! and writes the candidates and their log-probs as JSON to `target/score-candidates.json`
//! (what `scripts/llama_reference.py` compares against).
use std::time::Instant;

use sayzen_planner::kernels::Kernel;
use sayzen_planner::llm::{CandidateLp, Llm};
use sayzen_planner::prompt::{continuation, step_prompt, Format, PREAMBLE};

const BLOCKS: [&str; 15] = [
    "red", "blue", "green", "yellow", "purple", "orange", "pink", "white", "black", "brown",
    "gray", "cyan", "magenta", "gold", "silver",
];

fn p50(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).ok_or("usage: score MODEL.gguf [REPS]")?;
    let reps: usize = args.get(2).map(|r| r.parse()).transpose()?.unwrap_or(5);
    let t = Instant::now();
    let mut llm = Llm::load(std::path::Path::new(path))?;
    println!("loaded {} in {:.2} s", llm.name, t.elapsed().as_secs_f64());
    let texts = candidate_texts();
    let conts: Vec<String> = texts.iter().map(|c| continuation(c)).collect();
    let toks: Vec<Vec<u32>> = conts
        .iter()
        .map(|c| llm.tokenize(c))
        .collect::<Result<_, _>>()?;
    let instruction = "put the blue block in the green bowl";
    let history = vec!["pick up the blue block".to_string()];
    let prefix = step_prompt(instruction, &history);
    let pre_toks = llm.tokenize_start(PREAMBLE)?;
    let prefix_toks = llm.tokenize(&prefix)?;
    println!(
        "{} candidates ({} tokens), preamble {} tokens, step prefix {} tokens",
        texts.len(),
        toks.iter().map(|t| t.len()).sum::<usize>(),
        pre_toks.len(),
        prefix_toks.len()
    );
    // SCORE_KERNEL_ONLY: the kernel `SAYZEN_KERNEL` names alone (to profile it).
    if std::env::var_os("SCORE_KERNEL_ONLY").is_none() {
        compare_kernels(
            std::path::Path::new(path),
            &pre_toks,
            &prefix_toks,
            &toks,
            reps,
        )?;
    }
    let base = prefill(&mut llm, &pre_toks, reps)?;
    // SCORE_PREFILL_ONLY: no more (to profile the prefill).
    if std::env::var_os("SCORE_PREFILL_ONLY").is_some() {
        return Ok(());
    }

    let t = Instant::now();
    for _ in 0..5 {
        llm.extend(&base, &prefix_toks)?;
    }
    println!(
        "step prefix alone: {:.3} s",
        t.elapsed().as_secs_f64() / 5.0
    );
    let (batched, result) = score_batched(&mut llm, &base, &prefix_toks, &toks, reps, true)?;
    // The step before the prefix joined the trie's batch: prefix forward, then trie.
    let (two, two_lp) = score_batched(&mut llm, &base, &prefix_toks, &toks, reps, false)?;
    println!(
        "prefix forward, then trie forward: p50 {:.3} s over {reps}; largest |Δ log-prob| vs batched {:.2e}",
        p50(two),
        result
            .iter()
            .zip(&two_lp)
            .map(|(r, x)| (r.logprob - x.logprob).abs())
            .fold(0.0, f64::max)
    );
    write_json(
        &llm.name,
        &prefix,
        &conts,
        &result,
        &pre_toks,
        &prefix_toks,
        &toks,
    )?;
    let b = p50(batched.clone());
    scene_prompt(&mut llm, instruction, &history, &toks, reps, b)?;
    if std::env::var_os("SCORE_BATCHED_ONLY").is_some() {
        println!("batched: p50 {b:.3} s over {reps}");
        return Ok(());
    }
    let (sequential, seq) = score_sequential(&mut llm, &base, &prefix_toks, &toks, reps.min(3))?;
    let (naive, nv) = score_naive(&mut llm, &pre_toks, &prefix_toks, &toks)?;
    let seq_lp: Vec<f64> = seq.iter().map(|c| c.logprob).collect();
    print_comparison(
        &result,
        reps,
        (&batched, &sequential, &naive),
        (&seq_lp, &nv),
    );
    let mut order: Vec<usize> = (0..texts.len()).collect();
    order.sort_by(|&a, &b| result[b].logprob.total_cmp(&result[a].logprob));
    for &i in order.iter().take(5) {
        println!("  {:8.3}  {}", result[i].logprob, texts[i]);
    }
    Ok(())
}

/// The preamble's prefill `reps` times, printed: the first (the pool's threads start, the
/// buffers' pages are first touched) and the p50. Returns its cache.
fn prefill(
    llm: &mut Llm,
    pre_toks: &[u32],
    reps: usize,
) -> Result<sayzen_planner::llm::Primed, Box<dyn std::error::Error>> {
    let mut times = Vec::new();
    let mut base = None;
    for _ in 0..reps {
        let t = Instant::now();
        base = Some(llm.prime(pre_toks)?);
        times.push(t.elapsed().as_secs_f64());
    }
    let base = base.ok_or("no repetitions")?;
    let p = p50(times.clone());
    println!(
        "prefill: {} tokens p50 {:.3} s over {reps} = {:.0} tokens/s (the first {:.3} s)",
        pre_toks.len(),
        p,
        pre_toks.len() as f64 / p,
        times[0]
    );
    Ok(base)
}

/// The tuned model's prompt (`scene-1`): a one-line preamble, the table's objects in the
/// step prefix; the same candidates, the same batched forward, against the few-shot
/// step's `few_shot` seconds.
fn scene_prompt(
    llm: &mut Llm,
    instruction: &str,
    history: &[String],
    toks: &[Vec<u32>],
    reps: usize,
    few_shot: f64,
) -> Result<(), Box<dyn std::error::Error>> {
    let scene: Vec<String> = [
        "red block",
        "blue block",
        "yellow block",
        "green bowl",
        "red bowl",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let scene_prefix = llm.tokenize(&Format::Scene.step_prompt(&scene, instruction, history))?;
    let scene_base = llm.prime(&llm.tokenize_start(Format::Scene.preamble())?)?;
    let (scene_secs, _) = score_batched(llm, &scene_base, &scene_prefix, toks, reps, true)?;
    let sc = p50(scene_secs);
    println!(
        "scene-1 prompt (step prefix {} tokens after a {}-token preamble): p50 {sc:.3} s; few-shot {few_shot:.3} s ({:+.1}%)",
        scene_prefix.len(),
        scene_base.len(),
        100.0 * (sc / few_shot - 1.0)
    );
    Ok(())
}

/// The preamble's prefill and the batched step with the f32 products and with every
/// vector integer kernel this CPU runs (AVX2, AVX-512 VNNI, NEON), in this process, one
/// model loaded per kernel and the kernels taking turns within each repetition (so that
/// a busy spell of the machine falls on all of them): p50s, prefill tokens/s, the
/// largest log-prob difference from f32 and whether the 50 candidates rank alike.
fn compare_kernels(
    path: &std::path::Path,
    pre_toks: &[u32],
    prefix_toks: &[u32],
    toks: &[Vec<u32>],
    reps: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    struct Run {
        kernel: Kernel,
        llm: Llm,
        step: Vec<f64>,
        prefill: Vec<f64>,
        lp: Vec<CandidateLp>,
    }
    let mut runs: Vec<Run> = Vec::new();
    let kernels = [Kernel::F32, Kernel::Avx2, Kernel::Vnni, Kernel::Neon];
    for kernel in kernels.into_iter().filter(|k| k.available()) {
        let mut llm = Llm::load(path)?;
        // The kernel that runs: f32 where the file's weights are of types the integer
        // kernels do not read (Gemma 3's Q4_K_M), with why.
        let kernel = llm.set_kernel(kernel);
        if let Some(why) = llm.kernel_note() {
            println!("({why})");
        }
        if runs.iter().all(|r| r.kernel != kernel) {
            let (step, prefill, lp) = (Vec::new(), Vec::new(), Vec::new());
            runs.push(Run {
                kernel,
                llm,
                step,
                prefill,
                lp,
            });
        }
    }
    for _ in 0..reps {
        for r in runs.iter_mut() {
            let t = Instant::now();
            let base = r.llm.prime(pre_toks)?;
            r.prefill
                .push(pre_toks.len() as f64 / t.elapsed().as_secs_f64());
            let t = Instant::now();
            r.lp = r.llm.score_after(&base, prefix_toks, toks)?;
            r.step.push(t.elapsed().as_secs_f64());
        }
    }
    for r in &runs {
        println!(
            "kernel {}: 50-candidate step p50 {:.3} s over {reps}; prefill p50 {:.0} tokens/s",
            r.kernel.name(),
            p50(r.step.clone()),
            p50(r.prefill.clone())
        );
    }
    let f32_secs = p50(runs[0].step.clone());
    for r in &runs[1..] {
        compare(
            &runs[0].lp,
            &r.lp,
            f32_secs / p50(r.step.clone()),
            r.kernel.name(),
        );
    }
    Ok(())
}

/// One kernel's log-probs (`approx`) against f32's (`exact`).
fn compare(exact: &[CandidateLp], approx: &[CandidateLp], speedup: f64, name: &str) {
    let worst = exact
        .iter()
        .zip(approx)
        .map(|(a, b)| (a.logprob - b.logprob).abs())
        .fold(0.0, f64::max);
    let rank = |lp: &[CandidateLp]| {
        let mut order: Vec<usize> = (0..lp.len()).collect();
        order.sort_by(|&a, &b| lp[b].logprob.total_cmp(&lp[a].logprob));
        order
    };
    let (re, ra) = (rank(exact), rank(approx));
    let top5 = re[..5.min(re.len())]
        .iter()
        .map(|&i| (exact[i].logprob - approx[i].logprob).abs())
        .fold(0.0, f64::max);
    println!(
        "{name} vs f32: {speedup:.2}x faster; largest |Δ log-prob| {worst:.4} (top five {top5:.4}); ranking {}; best candidate {}",
        if re == ra { "the same" } else { "DIFFERENT" },
        if re.first() == ra.first() { "the same" } else { "DIFFERENT" }
    );
    // Where the orders part: the two candidates and their log-probs by both kernels.
    if let Some(at) = (0..re.len()).find(|&i| re[i] != ra[i]) {
        let (a, b) = (re[at], ra[at]);
        println!(
            "  first difference at rank {}: f32 {:.5} vs {:.5}, {name} {:.5} vs {:.5}",
            at + 1,
            exact[a].logprob,
            exact[b].logprob,
            approx[a].logprob,
            approx[b].logprob
        );
    }
}

/// The three methods' p50 and their largest log-prob differences from the batched one.
fn print_comparison(
    result: &[CandidateLp],
    reps: usize,
    (batched, sequential, naive): (&[f64], &[f64], &[f64]),
    (seq_lp, naive_lp): (&[f64], &[f64]),
) {
    let diff = |a: &[f64]| {
        result
            .iter()
            .zip(a)
            .map(|(r, x)| (r.logprob - x).abs())
            .fold(0.0, f64::max)
    };
    let (b, s, n) = (
        p50(batched.to_vec()),
        p50(sequential.to_vec()),
        p50(naive.to_vec()),
    );
    println!("batched (tree attention): p50 {b:.3} s over {reps}");
    println!(
        "sequential (one forward per trie node): p50 {s:.3} s; largest |Δ log-prob| vs batched {:.2e}",
        diff(seq_lp)
    );
    println!(
        "naive (whole prompt per candidate): {n:.3} s; largest |Δ log-prob| vs batched {:.2e}",
        diff(naive_lp)
    );
    println!(
        "speed-up: {:.1}x over naive, {:.1}x over sequential",
        n / b,
        s / b
    );
}

/// The 50 candidates: picks of 15 colours of block, places in 14 bowls, on 15 blocks,
/// at the five zones, and "done".
fn candidate_texts() -> Vec<String> {
    let mut texts: Vec<String> = Vec::new();
    for c in BLOCKS {
        texts.push(format!("pick up the {c} block"));
    }
    for c in &BLOCKS[..14] {
        texts.push(format!("place it in the {c} bowl"));
    }
    for c in BLOCKS {
        texts.push(format!("place it on the {c} block"));
    }
    for z in sayzen_schemas::vocab::ZONES {
        texts.push(sayzen_schemas::vocab::Task::PlaceAt(z).text());
    }
    texts.push("done".into());
    texts
}

type Timed<T> = Result<(Vec<f64>, T), Box<dyn std::error::Error>>;

/// The planner's scoring, `reps` times: the step prefix and the trie in one batch
/// (`joined`), or the prefix forward, then the trie's. The seconds, the scores.
fn score_batched(
    llm: &mut Llm,
    base: &sayzen_planner::llm::Primed,
    prefix_toks: &[u32],
    toks: &[Vec<u32>],
    reps: usize,
    joined: bool,
) -> Timed<Vec<CandidateLp>> {
    let mut secs = Vec::new();
    let mut result: Vec<CandidateLp> = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        result = if joined {
            llm.score_after(base, prefix_toks, toks)?
        } else {
            let state = llm.extend(base, prefix_toks)?;
            llm.score_detailed(&state, toks)?
        };
        secs.push(t.elapsed().as_secs_f64());
    }
    Ok((secs, result))
}

/// The trie one forward per node, `reps` times: the seconds of each, the scores.
fn score_sequential(
    llm: &mut Llm,
    base: &sayzen_planner::llm::Primed,
    prefix_toks: &[u32],
    toks: &[Vec<u32>],
    reps: usize,
) -> Timed<Vec<CandidateLp>> {
    let mut secs = Vec::new();
    let mut seq: Vec<CandidateLp> = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        let state = llm.extend(base, prefix_toks)?;
        seq = llm.score_sequential(&state, toks)?;
        secs.push(t.elapsed().as_secs_f64());
    }
    Ok((secs, seq))
}

/// Naive: every candidate's whole prompt in one forward, its tokens' log-probs read
/// from the distributions along it. Once: the seconds, the summed log-probs.
fn score_naive(
    llm: &mut Llm,
    pre_toks: &[u32],
    prefix_toks: &[u32],
    toks: &[Vec<u32>],
) -> Timed<Vec<f64>> {
    let mut nv = vec![0f64; toks.len()];
    let t = Instant::now();
    for (i, c) in toks.iter().enumerate() {
        let mut head = pre_toks.to_vec();
        head.extend(prefix_toks);
        let mut state = llm.prime(&head)?;
        let mut total = 0f64;
        for (k, &tk) in c.iter().enumerate() {
            total += state.next_logprob(tk) as f64;
            if k + 1 < c.len() {
                state = llm.extend(&state, &[tk])?;
            }
        }
        nv[i] = total;
    }
    Ok((vec![t.elapsed().as_secs_f64()], nv))
}

/// The candidates and their log-probs as JSON in `target/score-candidates.json`, what
/// `scripts/llama_reference.py` compares against.
fn write_json(
    model: &str,
    prefix: &str,
    conts: &[String],
    result: &[CandidateLp],
    pre_toks: &[u32],
    prefix_toks: &[u32],
    toks: &[Vec<u32>],
) -> Result<(), Box<dyn std::error::Error>> {
    let prompt_tokens: Vec<u32> = pre_toks.iter().chain(prefix_toks).copied().collect();
    let json = serde_json::json!({
        "model": model,
        "prompt": format!("{PREAMBLE}{prefix}"),
        "candidates": conts,
        "logprobs": result.iter().map(|c| c.logprob).collect::<Vec<_>>(),
        "prompt_tokens": prompt_tokens,
        "preamble_tokens": pre_toks.len(),
        "candidate_tokens": toks,
    });
    std::fs::create_dir_all("target")?;
    std::fs::write(
        "target/score-candidates.json",
        serde_json::to_string_pretty(&json)?,
    )?;
    println!("wrote target/score-candidates.json");
    Ok(())
}
