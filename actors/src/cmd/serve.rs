//! One actor per process: `sim`, `skills`, `recorder`, `planner`, and `router` (a bare
//! zenoh router). Each runs until Ctrl-C.

use anyhow::Result;
use sayzen_schemas::vocab::SKILLS;
use sayzen_schemas::SceneSpec;

use super::common::{build_info, serve, skill_source};
use super::exit::{usage, EXIT_OK};
use super::planner_args::PlannerArgs;
use crate::net::{Mode, Role, ZenohArgs};
use crate::recorder_actor::RecorderActorConfig;
use crate::sim_actor::SimActorConfig;
use crate::stack::StackConfig;

/// `sayzen sim`.
#[derive(clap::Args, Debug)]
pub struct SimCmd {
    /// Objects of the first episode (comma separated).
    #[arg(long, default_value = "red block,blue block,green bowl")]
    objects: String,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    clock: super::common::ClockArgs,
}

impl SimCmd {
    /// Runs the sim actor, hosting the bus.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let scene = SceneSpec {
            objects: self
                .objects
                .split(',')
                .map(|s| s.trim().to_string())
                .collect(),
            seed: self.seed,
            poses: None,
        };
        sayzen_sim::scene::layout(&scene).map_err(|e| usage(e.to_string()))?;
        let sim = SimActorConfig {
            scene,
            clock: self.clock.clock(1.0)?,
            ..Default::default()
        };
        let cfg = StackConfig {
            sim: Some(sim),
            ..Default::default()
        };
        serve(z, Role::Host, cfg).await
    }
}

/// `sayzen skills [--skill NAME]`.
#[derive(clap::Args, Debug)]
pub struct SkillsCmd {
    /// One skill to host.
    #[arg(long)]
    skill: Option<String>,
    /// Use the scripted experts instead of the learned policies.
    #[arg(long)]
    experts: bool,
    /// Folder of the learned policies (default: ./models, else the repository's).
    #[arg(long)]
    policies: Option<String>,
}

impl SkillsCmd {
    /// Runs the skill actors.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let skills = match &self.skill {
            None => SKILLS.to_vec(),
            Some(s) => match SKILLS.iter().find(|k| *k == s) {
                Some(k) => vec![*k],
                None => {
                    return Err(usage(format!(
                        "unknown skill `{s}` (known: {})",
                        SKILLS.join(", ")
                    )))
                }
            },
        };
        let cfg = StackConfig {
            skills,
            source: skill_source(self.experts, self.policies.as_deref()),
            ..Default::default()
        };
        serve(z, Role::Member, cfg).await
    }
}

/// `sayzen recorder --out FILE.mcap`.
#[derive(clap::Args, Debug)]
pub struct RecorderCmd {
    /// The MCAP file to write.
    #[arg(long)]
    out: String,
    /// Key expression to record (default sayzen/<robot>/**).
    #[arg(long)]
    topics: Option<String>,
}

impl RecorderCmd {
    /// Runs the recorder.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let recorder = Some(RecorderActorConfig {
            path: self.out,
            topics: self.topics,
            info: build_info("recorder"),
        });
        let cfg = StackConfig {
            recorder,
            ..Default::default()
        };
        serve(z, Role::Member, cfg).await
    }
}

/// `sayzen planner`.
#[derive(clap::Args, Debug)]
pub struct PlannerCmd {
    #[command(flatten)]
    planner: PlannerArgs,
}

impl PlannerCmd {
    /// Runs the planner actor, its plans kept in a state file by default.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let (scorer, mut cfg) = self.planner.load()?;
        if self.planner.state.is_none() {
            let base = std::env::var_os("XDG_STATE_HOME")
                .map(std::path::PathBuf::from)
                .or_else(|| {
                    std::env::var_os("HOME")
                        .map(|h| std::path::PathBuf::from(h).join(".local/state"))
                })
                .unwrap_or_else(|| std::path::PathBuf::from("."));
            let file = format!("planner-{}.jsonl", z.robot);
            cfg.state = Some(base.join("sayzen").join(file));
        }
        let cfg = StackConfig {
            planner: Some((scorer, cfg)),
            ..Default::default()
        };
        serve(z, Role::Member, cfg).await
    }
}

/// `sayzen router`: a router-mode session, listening (by default on
/// `tcp/127.0.0.1:7447`), until Ctrl-C.
pub async fn router(mut z: ZenohArgs) -> Result<u8> {
    if z.mode.is_none() {
        z.mode = Some(Mode::Router);
    }
    let session = z.open(Role::Host).await?;
    tracing::info!("router {} running; Ctrl-C to stop", session.zid());
    let _ = tokio::signal::ctrl_c().await;
    let _ = session.close().await;
    Ok(EXIT_OK)
}
