//! `sayzen demo`: one fixed pick-and-place plan, no language model.

use std::time::Duration;

use anyhow::Result;
use sayzen_schemas::vocab::{self, Predicate};
use sayzen_schemas::{Keys, Outcome, SceneSpec, WorldState};
use serde::Serialize;

use super::common::{keys_of, reset, skill_source, ClockArgs, HostStack};
use super::exit::{usage, EXIT_FAILED, EXIT_OK};
use crate::bus::{self, now_ns};
use crate::goal_client::send_goal;
use crate::net::ZenohArgs;

/// `sayzen demo "put the X block in the Y bowl"`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// The instruction: "put the <colour> block in the <colour> bowl".
    instruction: String,
    /// Seed of the scene layout.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Use the scripted experts as skills instead of the learned policies.
    #[arg(long)]
    experts: bool,
    /// Folder of the learned policies (default: ./models, else the repository's).
    #[arg(long)]
    policies: Option<String>,
    /// Where to write the recording (default runs/<time>.mcap).
    #[arg(long)]
    record: Option<String>,
    #[command(flatten)]
    clock: ClockArgs,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct StepReport {
    text: String,
    outcome: Outcome,
    ticks: u64,
    reason: String,
}

#[derive(Serialize)]
struct DemoReport {
    instruction: String,
    scene: SceneSpec,
    steps: Vec<StepReport>,
    predicate: String,
    success: bool,
    recording: Option<String>,
}

impl DemoArgs {
    /// Runs the demo; exit 0 only if `in(block, bowl)` holds at the end.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let (block, bowl) = parse_demo(&self.instruction)?;
        let clock = self.clock.clock(1.0)?;
        let keys = keys_of(z)?;
        let scene = demo_scene(&block, &bowl, self.seed);
        let host = HostStack {
            scene: scene.clone(),
            clock,
            source: skill_source(self.experts, self.policies.as_deref()),
            record: self.record.clone(),
            command: format!("demo {:?} --seed {}", self.instruction, self.seed),
            planner: None,
        };
        let (session, stack) = host.start(z, &keys).await?;
        let outcome = demo_steps(&session, &keys, &scene, &block, &bowl).await;
        let status = stack.stop().await?;
        let _ = session.close().await;
        let (steps, success) = outcome?;
        let report = DemoReport {
            instruction: self.instruction.clone(),
            scene,
            steps,
            predicate: format!("in({block}, {bowl})"),
            success,
            recording: status.as_ref().map(|s| s.path.clone()),
        };
        if self.json {
            println!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            print_report(&report, status.as_ref());
        }
        Ok(if success { EXIT_OK } else { EXIT_FAILED })
    }
}

fn print_report(report: &DemoReport, status: Option<&sayzen_schemas::RecorderStatus>) {
    for s in &report.steps {
        println!(
            "{:<32} {} after {} ticks ({})",
            s.text, s.outcome, s.ticks, s.reason
        );
    }
    let holds = if report.success {
        "holds"
    } else {
        "does not hold"
    };
    println!("{}: {holds}", report.predicate);
    if let Some(s) = status {
        let msgs: u64 = s.channels.iter().map(|c| c.messages).sum();
        println!(
            "recorded {msgs} messages on {} channels to {}",
            s.channels.len(),
            s.path
        );
    }
}

/// Parses the demo's one sentence shape, "put the X block in the Y bowl".
pub fn parse_demo(instruction: &str) -> Result<(String, String)> {
    let words: Vec<String> = instruction
        .to_lowercase()
        .split_whitespace()
        .map(|w| w.trim_matches(|c: char| !c.is_alphanumeric()).to_string())
        .collect();
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    match w.as_slice() {
        ["put", "the", x, "block", "in" | "into", "the", y, "bowl"] => {
            let block = format!("{x} block");
            let bowl = format!("{y} bowl");
            for o in [&block, &bowl] {
                vocab::parse_object(o).map_err(|e| usage(e.to_string()))?;
            }
            Ok((block, bowl))
        }
        _ => Err(usage(format!(
            "`sayzen demo` runs one fixed plan and understands only \"put the <colour> block in the <colour> bowl\" (got \"{instruction}\"); `sayzen run` takes free instructions"
        ))),
    }
}

/// The demo's scene: the named block and bowl, one more block and one more bowl.
pub fn demo_scene(block: &str, bowl: &str, seed: u64) -> SceneSpec {
    let colors: Vec<&str> = vocab::COLORS.iter().map(|c| c.0).collect();
    let pick = |skip: &str, k: u64| {
        let free: Vec<&&str> = colors.iter().filter(|c| !skip.starts_with(**c)).collect();
        free[(seed.wrapping_add(k) % free.len() as u64) as usize].to_string()
    };
    SceneSpec {
        objects: vec![
            block.to_string(),
            format!("{} block", pick(block, 0)),
            bowl.to_string(),
            format!("{} bowl", pick(bowl, 3)),
        ],
        seed,
        poses: None,
    }
}

async fn demo_steps(
    session: &zenoh::Session,
    keys: &Keys,
    scene: &SceneSpec,
    block: &str,
    bowl: &str,
) -> Result<(Vec<StepReport>, bool)> {
    reset(session, keys, scene).await?;
    eprintln!("scene: {}", scene.objects.join(", "));
    let plan = format!("demo{}", now_ns() % 1_000_000);
    let mut steps = Vec::new();
    let texts = [
        ("pick", format!("pick up the {block}")),
        ("place", format!("place it in the {bowl}")),
    ];
    for (k, (skill, text)) in texts.into_iter().enumerate() {
        eprintln!("step {}: {text}", k + 1);
        let r = send_goal(session, keys, skill, &plan, k, &text).await?;
        eprintln!("step {}: {} after {} ticks", k + 1, r.outcome, r.ticks);
        let ok = r.outcome == Outcome::Succeeded;
        steps.push(StepReport {
            text,
            outcome: r.outcome,
            ticks: r.ticks,
            reason: r.reason,
        });
        if !ok {
            break;
        }
    }
    // Let the block settle before judging.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let state: WorldState = bus::get(session, &keys.sim_state(), Duration::from_secs(5)).await?;
    let pred = Predicate::In(block.to_string(), bowl.to_string());
    Ok((steps, pred.holds(&state)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_demo_reads_one_sentence_shape_and_names_what_it_wants() {
        let (block, bowl) = parse_demo("Put the blue block into the green bowl.").unwrap();
        assert_eq!(
            (block.as_str(), bowl.as_str()),
            ("blue block", "green bowl")
        );
        let e = parse_demo("stack the blocks").unwrap_err().to_string();
        assert!(e.contains("sayzen run"), "{e}");
        assert!(parse_demo("put the teal block in the green bowl").is_err());
        let scene = demo_scene("blue block", "green bowl", 3);
        assert_eq!(scene.objects.len(), 4);
        assert!(!scene.objects[1].starts_with("blue"));
        assert!(!scene.objects[3].starts_with("green"));
    }
}
