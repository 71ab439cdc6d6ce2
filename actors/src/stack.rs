//! Several actors in one process on one zenoh session: what `sayzen demo` (and tests) run.

use std::collections::BTreeMap;

use anyhow::{anyhow, bail, Result};
use sayzen_schemas::vocab::{CameraSettings, SKILLS};
use sayzen_schemas::{Keys, RecorderStatus};
use tokio::sync::{oneshot, watch};
use tokio::task::JoinHandle;
use zenoh::Session;

use crate::planner_actor::{self, PlannerConfig, SharedScorer};
use crate::recorder_actor::{self, RecorderActorConfig};
use crate::sim_actor::{self, SimActorConfig};
use crate::skills_actor::{self, SkillDriver};

/// Where the skill actors' policies come from.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum SkillSource {
    /// The scripted experts.
    #[default]
    Experts,
    /// Learned policies: `<dir>/<skill>-<variant>.safetensors` (+ `.json`).
    Learned {
        /// Folder of the weights.
        dir: std::path::PathBuf,
        /// `film`, `xattn` or `onehot`.
        variant: String,
    },
}

impl SkillSource {
    /// The driver of each skill in `skills`, loading the encoder once; a learned
    /// network trained on another camera than `camera` (the sim's) is refused.
    pub fn drivers(
        &self,
        skills: &[&'static str],
        camera: Option<&CameraSettings>,
    ) -> Result<Vec<SkillDriver>> {
        match self {
            SkillSource::Experts => Ok(skills.iter().map(|_| SkillDriver::Expert).collect()),
            SkillSource::Learned { dir, variant } => {
                if skills.is_empty() {
                    return Ok(Vec::new());
                }
                let encoder = std::sync::Arc::new(
                    sayzen_skills::encoder::Encoder::from_cache().map_err(anyhow::Error::from)?,
                );
                skills
                    .iter()
                    .map(|skill| {
                        let path = dir.join(format!("{skill}-{variant}.safetensors"));
                        let policy = sayzen_skills::runner::SkillPolicy::load(&path).map_err(|e| {
                            anyhow!("cannot load the {skill} policy: {e} (train it with `sayzen train --skill {skill} --variant {variant}`, or pass --experts)")
                        })?;
                        policy.check_camera(camera).map_err(|e| {
                            anyhow!("cannot use the {skill} policy {}: {e} (train it again with `sayzen train --skill all`, or pass --experts)", path.display())
                        })?;
                        // The value network (affordance) is optional: without one, the
                        // skill answers `affordance` with the scripted feasibility check.
                        let vpath = dir.join(format!("{skill}-{variant}-value.safetensors"));
                        let value = if vpath.exists() {
                            let v = sayzen_skills::value::ValueNet::load(&vpath).map_err(|e| {
                                anyhow!("cannot load the {skill} value network: {e}")
                            })?;
                            v.check_camera(camera).map_err(|e| {
                                anyhow!("cannot use the {skill} value network {}: {e} (train it again with `sayzen train --skill all`)", vpath.display())
                            })?;
                            Some(std::sync::Arc::new(v))
                        } else {
                            None
                        };
                        Ok(SkillDriver::Learned {
                            policy: std::sync::Arc::new(policy),
                            encoder: encoder.clone(),
                            value,
                        })
                    })
                    .collect()
            }
        }
    }
}

/// Running actors and the switch that stops them.
pub struct Stack {
    shutdown: watch::Sender<bool>,
    actors: Vec<(String, JoinHandle<Result<()>>)>,
    recorder: Option<JoinHandle<Result<RecorderStatus>>>,
}

/// Which actors a stack runs.
#[derive(Clone, Default)]
pub struct StackConfig {
    /// The sim, if any.
    pub sim: Option<SimActorConfig>,
    /// Skill actors to host (by name).
    pub skills: Vec<&'static str>,
    /// What drives them.
    pub source: SkillSource,
    /// The recorder, if any.
    pub recorder: Option<RecorderActorConfig>,
    /// The planner, if any: its language model and settings.
    pub planner: Option<(SharedScorer, PlannerConfig)>,
}

impl std::fmt::Debug for StackConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StackConfig")
            .field("sim", &self.sim)
            .field("skills", &self.skills)
            .field("source", &self.source)
            .field("recorder", &self.recorder)
            .field("planner", &self.planner.as_ref().map(|(_, c)| c))
            .finish()
    }
}

impl StackConfig {
    /// Sim, every skill, and a recorder writing `path`.
    pub fn full(sim: SimActorConfig, path: Option<String>) -> Self {
        StackConfig {
            sim: Some(sim),
            skills: SKILLS.to_vec(),
            source: SkillSource::Experts,
            recorder: path.map(|path| RecorderActorConfig {
                path,
                topics: None,
                info: BTreeMap::new(),
            }),
            planner: None,
        }
    }
}

impl Stack {
    /// Starts the actors on `session`; returns once the recorder (if any) is subscribed, so
    /// that nothing published afterwards is missed.
    pub async fn start(session: &Session, keys: &Keys, cfg: StackConfig) -> Result<Stack> {
        // The skills' networks first: a refusal (a missing file, another camera) leaves
        // no recording behind. The sim's camera, or where this process hosts none, the
        // one this build's sim renders.
        let camera = match &cfg.sim {
            Some(sc) => sc.sim.camera.clone(),
            None => sayzen_sim::SimConfig::default().camera,
        };
        let drivers = cfg.source.drivers(&cfg.skills, camera.as_ref())?;
        let (shutdown, rx) = watch::channel(false);
        let mut recorder = None;
        if let Some(rc) = cfg.recorder {
            let (ready_tx, ready_rx) = oneshot::channel();
            recorder = Some(tokio::spawn(recorder_actor::run(
                session.clone(),
                keys.clone(),
                rc,
                rx.clone(),
                Some(ready_tx),
            )));
            ready_rx
                .await
                .map_err(|_| anyhow!("the recorder stopped before it started"))?;
        }
        let mut actors = Vec::new();
        let mut readies = Vec::new();
        for (skill, driver) in cfg.skills.into_iter().zip(drivers) {
            let (tx, ready) = oneshot::channel();
            readies.push(ready);
            actors.push((
                format!("skills/{skill}"),
                tokio::spawn(skills_actor::run(
                    session.clone(),
                    keys.clone(),
                    skill,
                    driver,
                    rx.clone(),
                    Some(tx),
                )),
            ));
        }
        if let Some((scorer, pc)) = cfg.planner {
            let (tx, ready) = oneshot::channel();
            readies.push(ready);
            actors.push((
                "planner".to_string(),
                tokio::spawn(planner_actor::serve(
                    session.clone(),
                    keys.clone(),
                    scorer,
                    pc,
                    rx.clone(),
                    Some(tx),
                )),
            ));
        }
        if let Some(sc) = cfg.sim {
            let (tx, ready) = oneshot::channel();
            readies.push(ready);
            actors.push((
                "sim".to_string(),
                tokio::spawn(sim_actor::run(
                    session.clone(),
                    keys.clone(),
                    sc,
                    rx.clone(),
                    Some(tx),
                )),
            ));
        }
        for (i, ready) in readies.into_iter().enumerate() {
            if ready.await.is_err() {
                // The actor ended without saying it was ready: say why it ended.
                let (name, handle) = actors.swap_remove(i);
                let why = match handle.await {
                    Ok(Err(e)) => format!("{e:#}"),
                    Ok(Ok(())) => "it ended without an error".to_string(),
                    Err(e) => format!("its task failed: {e}"),
                };
                bail!("{name} stopped before it was ready: {why}");
            }
        }
        Ok(Stack {
            shutdown,
            actors,
            recorder,
        })
    }

    /// A receiver that turns true when the stack is stopped.
    pub fn stopped(&self) -> watch::Receiver<bool> {
        self.shutdown.subscribe()
    }

    /// Whether an actor has ended (with an error) before being stopped.
    pub fn failed(&self) -> Option<String> {
        self.actors
            .iter()
            .find(|(_, h)| h.is_finished())
            .map(|(name, _)| name.clone())
    }

    /// Stops every actor, then the recorder (so it records the others' last messages), and
    /// returns the recorder's final counters.
    pub async fn stop(self) -> Result<Option<RecorderStatus>> {
        let _ = self.shutdown.send(true);
        for (name, h) in self.actors {
            match h.await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => tracing::error!("{name}: {e:#}"),
                Err(e) => tracing::error!("{name} panicked: {e}"),
            }
        }
        match self.recorder {
            Some(h) => Ok(Some(h.await.map_err(|e| anyhow!("recorder: {e}"))??)),
            None => Ok(None),
        }
    }
}
