//! The planner's integer kernels (AVX-512 VNNI on the GGUF's own blocks, where this CPU
//! has it) against the portable f32 path, on the real SmolLM2 with the shipped adapter
//! as `sayzen run` loads it: every candidate's log-likelihood within 0.05 and the same
//! ranking, on a first step and on one after a pick. On a CPU without VNNI the fastest
//! kernel is the f32 path itself, and the test checks that `SAYZEN_KERNEL=f32`'s path
//! is what runs.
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

#[test]
fn the_integer_kernels_score_as_the_portable_f32_path_does() {
    for history in [vec![], vec!["pick up the blue block".to_string()]] {
        let (f32_ran, texts, exact) = scores(Kernel::F32, &history);
        assert_eq!(f32_ran, Kernel::F32);
        let (ran, _, fast) = scores(Kernel::detect(), &history);
        assert_eq!(ran, Kernel::detect());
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
    }
}
