//! `sayzen run`: plan and carry out one instruction with everything in this process.

use std::time::Duration;

use anyhow::Result;
use sayzen_schemas::{PlanEvent, PlanState, SceneSpec, WorldState};

use super::common::{
    check_predicates, check_text, keys_of, print_event, reset, skill_source, step_lines, ClockArgs,
    HostStack,
};
use super::exit::{usage, EXIT_FAILED, EXIT_OK};
use super::planner_args::PlannerArgs;
use crate::bus;
use crate::client;
use crate::net::ZenohArgs;

/// `sayzen run "<instruction>"`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The instruction, e.g. "put the blue block in the green bowl".
    instruction: String,
    /// Seed of the scene layout.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A scene as JSON (`{"objects": [...], "seed": N}`); default: three blocks and
    /// two bowls.
    #[arg(long)]
    scene: Option<String>,
    /// A success predicate that must hold at the end, e.g. "in(blue block, green
    /// bowl)" (repeatable).
    #[arg(long)]
    success: Vec<String>,
    #[command(flatten)]
    planner: PlannerArgs,
    /// Use the scripted experts as skills instead of the learned policies.
    #[arg(long)]
    experts: bool,
    /// Where to write the recording (default runs/<time>.mcap).
    #[arg(long)]
    record: Option<String>,
    #[command(flatten)]
    clock: ClockArgs,
    /// Serve a Foxglove WebSocket for live viewing (default address 127.0.0.1:8765).
    #[arg(long, num_args = 0..=1, default_missing_value = crate::foxglove_ws::DEFAULT_ADDR, value_name = "ADDR")]
    viz: Option<String>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

/// The scene of `sayzen run` without `--scene`.
pub fn default_run_scene(seed: u64) -> SceneSpec {
    SceneSpec {
        objects: [
            "red block",
            "blue block",
            "yellow block",
            "green bowl",
            "blue bowl",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        seed,
        poses: None,
    }
}

impl RunArgs {
    fn scene(&self) -> Result<SceneSpec> {
        let scene = match &self.scene {
            Some(s) => {
                serde_json::from_str::<SceneSpec>(s).map_err(|e| usage(format!("--scene: {e}")))?
            }
            None => default_run_scene(self.seed),
        };
        sayzen_sim::scene::layout(&scene).map_err(|e| usage(format!("--scene: {e}")))?;
        Ok(scene)
    }

    /// Plans and carries out the instruction; exit 0 only if the plan succeeded and the
    /// `--success` predicates hold.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let text = check_text(&self.instruction)?.to_string();
        check_predicates(&self.success)?;
        let clock = self.clock.clock(5.0)?;
        self.planner.config()?;
        let scene = self.scene()?;
        let keys = keys_of(z)?;
        let host = HostStack {
            scene: scene.clone(),
            clock,
            source: skill_source(self.experts, None),
            record: self.record.clone(),
            command: format!("run {:?}", self.instruction),
            planner: Some(self.planner.load()?),
        };
        let (session, stack) = host.start(z, &keys).await?;
        let json = self.json;
        let outcome = async {
            let _viz = match &self.viz {
                Some(addr) => Some(crate::foxglove_ws::serve(&session, &keys, addr).await?),
                None => None,
            };
            reset(&session, &keys, &scene).await?;
            eprintln!("scene: {}", scene.objects.join(", "));
            let mut print = |ev: &PlanEvent| {
                if !json {
                    print_event(ev)
                }
            };
            let status = client::instruct_and_follow(
                &session,
                &keys,
                &text,
                &self.success,
                &mut print,
                &mut client::Answerer::Terminal,
            )
            .await?;
            let state: WorldState =
                bus::get(&session, &keys.sim_state(), Duration::from_secs(5)).await?;
            anyhow::Ok((status, state))
        }
        .await;
        let rec = stack.stop().await?;
        let _ = session.close().await;
        let (status, state) = outcome?;
        if self.json {
            let doc = serde_json::json!({
                "instruction": self.instruction,
                "scene": scene,
                "success": self.success,
                "plan": status,
                "held": state.held,
                "recording": rec.as_ref().map(|s| s.path.clone()),
            });
            println!("{doc}");
        } else {
            println!("plan {}: {}", status.plan_id, status.state);
            for line in step_lines(&status) {
                println!("{line}");
            }
            if let Some(s) = &rec {
                println!("recording: {}", s.path);
            }
        }
        Ok(if status.state == PlanState::Succeeded {
            EXIT_OK
        } else {
            EXIT_FAILED
        })
    }
}
