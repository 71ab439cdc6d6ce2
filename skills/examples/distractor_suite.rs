//! Writes an evaluation suite of same-colour distractor scenes (`data::Colours::Distractor`,
//! on seeds no training or evaluation inside `sayzen train` draws): a block with a bowl
//! of its own colour 0.5 to 3 cm beside it, both pinned. Half the episodes move that
//! block into another bowl (or onto another block when the scene has no other bowl):
//! the pick must take the block, not the bowl beside it; the other half put another
//! block into that bowl: the place must aim for the bowl, not the block beside it.
//! `cargo run --release -p sayzen-skills --example distractor_suite -- [N] > suites/distractor.jsonl`
use sayzen_schemas::vocab::{blocks, bowls, Predicate};
use sayzen_skills::data::{beside_pair, scene, Colours};

/// Far from every seed `sayzen train` draws (demonstrations from 0, DAgger from 2^36,
/// evaluation from 2^40).
const SUITE_SEED: u64 = 1 << 44;

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let mut k = 0;
    let mut seed = SUITE_SEED;
    while k < n {
        seed += 1;
        let s = scene(seed, Colours::Distractor);
        let Some((block, bowl)) = beside_pair(&s) else {
            continue;
        };
        let (block, bowl) = (block.clone(), bowl.clone());
        let other_bowl = bowls(&s).into_iter().find(|b| **b != bowl).cloned();
        let other_block = blocks(&s).into_iter().find(|b| **b != block).cloned();
        let (instruction, success) = match (k % 2, other_bowl, other_block) {
            (0, Some(y), _) => (
                format!("put the {block} in the {y}"),
                Predicate::In(block.clone(), y),
            ),
            (0, None, Some(z)) => (
                format!("stack the {block} on the {z}"),
                Predicate::On(block.clone(), z),
            ),
            (_, _, Some(z)) => (
                format!("put the {z} in the {bowl}"),
                Predicate::In(z, bowl.clone()),
            ),
            _ => continue,
        };
        k += 1;
        let line = serde_json::json!({
            "id": format!("distractor-{k:03}"),
            "category": if k % 2 == 1 { "distractor-pick" } else { "distractor-place" },
            "instruction": instruction,
            "scene": s,
            "success": [success.to_string()],
        });
        println!("{line}");
    }
}
