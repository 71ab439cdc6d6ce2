//! The planner's integer kernels (AVX2, AVX-512 VNNI on the GGUF's own blocks, where this
//! CPU has them; the portable integers where it has neither) against the portable f32
//! path, on the real SmolLM2 with the shipped adapter as `sayzen run` loads it: every
//! candidate's log-likelihood within 0.05 and the same ranking, on a first step and on
//! one after a pick; and every vector kernel the same scores as the others, bit for bit.
use sayzen::cmd::PlannerArgs;
use sayzen_planner::kernels::Kernel;
use sayzen_planner::llm::{CandidateLp, Llm, StepScorer};
use sayzen_planner::prompt::{self, Format};
use sayzen_planner::suite::scene_state;

fn scores(kernel: Kernel, history: &[String]) -> (Kernel, Vec<String>, Vec<CandidateLp>) {
    let args = PlannerArgs::default();
    let model = args.model_path().expect("SmolLM2");
    let sha = sayzen_skills::models::sha256_file(&model).expect("hash");
    let (_, adapter) = args.adapter(&sha).expect("adapter").expect("shipped");
    let mut llm = Llm::load(&model).expect("load");
    let ran = llm.set_kernel(kernel);
    llm.apply_adapter(&adapter).expect("merge");
    let format = Format::parse(&adapter.format).expect("format");
    let mut scorer = StepScorer::new(llm, format).expect("preamble");
    let objects: Vec<String> = ["red block", "blue block", "green bowl", "blue bowl"]
        .iter()
        .map(|o| o.to_string())
        .collect();
    let state = scene_state(&objects);
    let skills = prompt::skill_specs(&["pick", "place"]);
    let texts: Vec<String> = prompt::candidates(&skills, &state, false)
        .into_iter()
        .map(|c| c.text)
        .collect();
    let instruction = "put the blue block in the green bowl";
    let lp = scorer
        .step(&objects, instruction, history, &texts)
        .expect("scores");
    (ran, texts, lp)
}

fn order(lp: &[CandidateLp]) -> Vec<usize> {
    let mut o: Vec<usize> = (0..lp.len()).collect();
    o.sort_by(|&a, &b| lp[b].logprob.total_cmp(&lp[a].logprob));
    o
}

/// The integer kernels to check here: every vector one this CPU runs, else the portable
/// integers (the oracle, slow but the same integers).
fn integer_kernels() -> Vec<Kernel> {
    let fast: Vec<Kernel> = [Kernel::Avx2, Kernel::Vnni]
        .into_iter()
        .filter(|k| k.available())
        .collect();
    match fast.is_empty() {
        true => vec![Kernel::Int8Portable],
        false => fast,
    }
}

#[test]
fn the_integer_kernels_score_as_the_portable_f32_path_does() {
    for history in [vec![], vec!["pick up the blue block".to_string()]] {
        let (f32_ran, texts, exact) = scores(Kernel::F32, &history);
        assert_eq!(f32_ran, Kernel::F32);
        let mut first: Option<Vec<CandidateLp>> = None;
        for kernel in integer_kernels() {
            let (ran, _, fast) = scores(kernel, &history);
            assert_eq!(ran, kernel);
            let worst = exact
                .iter()
                .zip(&fast)
                .map(|(a, b)| (a.logprob - b.logprob).abs())
                .fold(0.0, f64::max);
            eprintln!(
                "{} against f32 after {history:?}: {} candidates, largest |Δ log-prob| {worst:.4}",
                ran.name(),
                texts.len()
            );
            assert!(worst < 0.05, "{worst}");
            assert_eq!(order(&exact), order(&fast), "{texts:?}");
            // Every integer kernel sums the same integers: the same scores, bit for bit
            // (what `sayzen verify` relies on to score a recording again elsewhere).
            if let Some(f) = &first {
                let same = f.iter().zip(&fast).all(|(a, b)| a.logprob == b.logprob);
                assert!(same, "{} differs from the first integer kernel", ran.name());
            }
            first.get_or_insert(fast);
        }
    }
}
