//! The sim's control loop without the clock: a world and the rule for the ticks on which
//! no command arrived. The sim actor and `sayzen verify` both run their worlds through
//! this, so a re-simulation applies commands exactly as the live run did.

use sayzen_schemas::{Action, CmdRef, EpisodeSpec, Header, Observation, SceneSpec};

use crate::{Frame, SimConfig, SimError, World};

/// A world driven tick by tick by optional commands.
pub struct Driver {
    world: World,
    suction: bool,
}

impl Driver {
    /// A driver of a fresh world reset to `scene`.
    pub fn new(cfg: SimConfig, scene: &SceneSpec) -> Result<Driver, SimError> {
        Ok(Driver {
            world: World::new(cfg, scene)?,
            suction: false,
        })
    }

    /// Starts a new episode in a world built afresh (as [`World::new`] does, so that a
    /// recorded episode re-simulates from its spec alone). On error nothing changes.
    pub fn reset(&mut self, scene: &SceneSpec) -> Result<(), SimError> {
        self.world = World::new(self.world.config().clone(), scene)?;
        self.suction = false;
        Ok(())
    }

    /// One control tick: `cmd` if one arrived since the last tick, else hold still with
    /// the suction as it was. Returns which command was applied.
    pub fn step(&mut self, cmd: Option<&Action>) -> Option<CmdRef> {
        let hold = Action {
            suction: self.suction,
            ..Default::default()
        };
        let action = cmd.unwrap_or(&hold);
        self.suction = action.suction;
        self.world.step(action);
        cmd.map(|a| CmdRef {
            source: a.header.source.clone(),
            seq: a.header.seq,
        })
    }

    /// What the robot senses now, naming the command of the last step, with the frame.
    pub fn observe(&self, header: Header, cmd: Option<CmdRef>) -> (Observation, Option<Frame>) {
        let (mut obs, frame) = self.world.observe_with_frame(header);
        obs.cmd = cmd;
        (obs, frame)
    }

    /// The episode as the sim publishes it on `sim/episode`: scene, settings, build.
    pub fn episode(&self, header: Header) -> EpisodeSpec {
        EpisodeSpec {
            header,
            scene: self.world.scene().clone(),
            sim: Some(self.world.config().clone()),
            build: Some(concat!("sayzen ", env!("CARGO_PKG_VERSION")).to_string()),
        }
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }
}
