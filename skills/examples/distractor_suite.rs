//! Writes an evaluation suite of same-colour distractor scenes (`data::Colours::Distractor`,
//! on seeds no training or evaluation inside `sayzen train` draws): a block with a bowl
//! of its own colour 0.5 to 3 cm beside it, both pinned. Half the episodes move that
//! block into another bowl (one of a colour the scene lacks is added, unpinned, when it
//! has no other): the pick must take the block, not the bowl beside it; the other half
//! put another block into that bowl: the place must aim for the bowl, not the block
//! beside it. (A first version stacked the block on another one where the scene had no
//! other bowl: 26 of its 100 episodes were stacks, which test the place's precision on
//! a block, not the distractor; docs/SKILLS.md reports both.)
//! `cargo run --release -p sayzen-skills --example distractor_suite -- [N] > suites/distractor.jsonl`
use sayzen_schemas::vocab::{blocks, bowls, Predicate, COLORS, MAX_OBJECTS};
use sayzen_skills::data::{beside_pair, held_out_role, scene, Colours};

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
        let mut s = s.clone();
        let other_bowl = match bowls(&s).into_iter().find(|b| **b != bowl).cloned() {
            Some(b) => b,
            None => {
                // A bowl of a training colour the scene lacks (never the held-out orange).
                let Some(c) = COLORS
                    .iter()
                    .map(|c| format!("{} bowl", c.0))
                    .find(|b| !s.objects.contains(b) && !held_out_role(b))
                else {
                    continue;
                };
                s.objects.push(c.clone());
                c
            }
        };
        let other_block = blocks(&s).into_iter().find(|b| **b != block).cloned();
        let (instruction, success) = match (k % 2, other_block) {
            (0, _) => (
                format!("put the {block} in the {other_bowl}"),
                Predicate::In(block.clone(), other_bowl),
            ),
            (_, Some(z)) => (
                format!("put the {z} in the {bowl}"),
                Predicate::In(z, bowl.clone()),
            ),
            _ => continue,
        };
        if s.objects.len() > MAX_OBJECTS {
            continue;
        }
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
