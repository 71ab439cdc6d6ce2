//! Writes an evaluation suite of plans whose later steps meet a target the earlier ones
//! crowded (on seeds no training or evaluation inside `sayzen train` draws, nor the
//! distractor suite): a third of the episodes put two blocks into one bowl, a third
//! every block of the scene (three) into one bowl, a third build a tower of three. Each
//! instruction is one plain template per kind, so what it measures is the skills on
//! crowded targets, not the language.
//! `cargo run --release -p sayzen-skills --example crowded_suite -- [N] > suites/crowded.jsonl`
use rand::{seq::SliceRandom, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::vocab::{Predicate, COLORS};
use sayzen_skills::data::held_out_role;

/// Far from every seed `sayzen train` draws (demonstrations from 0, DAgger from 2^36,
/// evaluation from 2^40) and from the distractor suite's (2^44).
const SUITE_SEED: u64 = 1 << 45;

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(30);
    for k in 0..n {
        let seed = SUITE_SEED + k;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut colours: Vec<&str> = COLORS.iter().map(|c| c.0).collect();
        colours.shuffle(&mut rng);
        // Training roles only: no purple block, no orange bowl.
        let blocks: Vec<String> = colours
            .iter()
            .map(|c| format!("{c} block"))
            .filter(|b| !held_out_role(b))
            .take(3)
            .collect();
        let bowl_colours: Vec<String> = colours
            .iter()
            .rev()
            .map(|c| format!("{c} bowl"))
            .filter(|b| !held_out_role(b))
            .collect();
        let bowl = bowl_colours[0].clone();
        let (kind, instruction, success, objects) = match k % 3 {
            0 => (
                "two-in-one-bowl",
                format!("put the {} and the {} in the {bowl}", blocks[0], blocks[1]),
                vec![
                    Predicate::In(blocks[0].clone(), bowl.clone()),
                    Predicate::In(blocks[1].clone(), bowl.clone()),
                ],
                // A second bowl, so that "the bowl" has to be read.
                vec![bowl.clone(), bowl_colours[1].clone()],
            ),
            1 => (
                "all-in-one-bowl",
                format!("put all the blocks in the {bowl}"),
                blocks
                    .iter()
                    .map(|b| Predicate::In(b.clone(), bowl.clone()))
                    .collect(),
                vec![bowl.clone()],
            ),
            _ => (
                "tower-of-three",
                format!(
                    "stack the {} on the {}, then the {} on the {}",
                    blocks[1], blocks[0], blocks[2], blocks[1]
                ),
                vec![
                    Predicate::On(blocks[1].clone(), blocks[0].clone()),
                    Predicate::On(blocks[2].clone(), blocks[1].clone()),
                ],
                vec![],
            ),
        };
        let line = serde_json::json!({
            "id": format!("crowded-{:03}", k + 1),
            "category": kind,
            "instruction": instruction,
            "scene": {
                "objects": blocks.iter().chain(&objects).collect::<Vec<_>>(),
                "seed": seed,
            },
            "success": success.iter().map(|p| p.to_string()).collect::<Vec<_>>(),
        });
        println!("{line}");
    }
}
