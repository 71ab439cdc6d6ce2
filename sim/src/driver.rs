//! The sim's control loop without the clock: a world and the rule for the ticks on which
//! no command arrived. The sim actor and `sayzen verify` both run their worlds through
//! this, so a re-simulation applies commands exactly as the live run did.

use sayzen_schemas::vocab::Clock;
use sayzen_schemas::{Action, CmdRef, EpisodeSpec, Header, Observation, SceneSpec};

use crate::{Frame, SimConfig, SimError, World};

/// A command that does not answer the current tick in lockstep.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{sender} answered tick {answered}, but the sim is at tick {now}")]
pub struct StaleCmd {
    /// The tick the command answered.
    pub answered: u64,
    /// The sim's tick.
    pub now: u64,
    /// Who sent it.
    pub sender: String,
}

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

    /// Lockstep: the tick that `cmd` drives, when it answers the observation of the
    /// current tick (its header's tick is the world's); otherwise nothing changes and the
    /// error says which tick it answered. Returns which command was applied.
    pub fn answer(&mut self, cmd: &Action) -> Result<Option<CmdRef>, StaleCmd> {
        let now = self.world.tick();
        if cmd.header.tick != now {
            return Err(StaleCmd {
                answered: cmd.header.tick,
                now,
                sender: cmd.header.source.clone(),
            });
        }
        Ok(self.step(Some(cmd)))
    }

    /// What the robot senses now, naming the command of the last step, with the frame.
    pub fn observe(&self, header: Header, cmd: Option<CmdRef>) -> (Observation, Option<Frame>) {
        let (mut obs, frame) = self.world.observe_with_frame(header);
        obs.cmd = cmd;
        (obs, frame)
    }

    /// The episode as the sim publishes it on `sim/episode`: scene, settings, build and
    /// the clock that advances it.
    pub fn episode(&self, header: Header, clock: Clock) -> EpisodeSpec {
        EpisodeSpec {
            header,
            scene: self.world.scene().clone(),
            sim: Some(self.world.config().clone()),
            build: Some(concat!("sayzen ", env!("CARGO_PKG_VERSION")).to_string()),
            clock: Some(clock),
        }
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(tick: u64, seq: u64) -> Action {
        Action {
            header: Header {
                tick,
                seq,
                ..Header::new("skills/pick")
            },
            dz: -0.01,
            ..Default::default()
        }
    }

    #[test]
    fn lockstep_steps_only_on_an_answer_to_the_current_tick() {
        let scene = SceneSpec {
            objects: vec!["red block".into()],
            seed: 1,
            poses: None,
        };
        let mut d = Driver::new(SimConfig::without_camera(), &scene).unwrap();
        let before = d.world().state_hash();
        let err = d.answer(&cmd(3, 0)).unwrap_err();
        assert_eq!((err.answered, err.now), (3, 0));
        assert!(
            err.to_string().contains("skills/pick answered tick 3"),
            "{err}"
        );
        assert_eq!(d.world().tick(), 0);
        assert_eq!(d.world().state_hash(), before);
        let applied = d.answer(&cmd(0, 7)).unwrap().unwrap();
        assert_eq!((applied.seq, d.world().tick()), (7, 1));
        // The same answer twice drives one tick only.
        assert!(d.answer(&cmd(0, 8)).is_err());
        assert_eq!(d.world().tick(), 1);
    }
}
