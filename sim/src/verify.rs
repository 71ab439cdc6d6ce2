//! Re-simulation of a recording: a fresh world per recorded episode, the recorded
//! commands applied at the ticks the sim applied them, every recorded observation
//! compared field by field (by hash) with the re-simulated one.
//!
//! The recording is handed in as decoded messages in log-time order; reading MCAP is the
//! recorder crate's business.

use std::collections::BTreeMap;

use sayzen_schemas::vocab::Clock;
use sayzen_schemas::{Action, EpisodeSpec, Header, Observation};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::{Driver, SimConfig};

/// One recorded message that re-simulation reads.
#[derive(Clone, Debug)]
pub enum Record {
    /// `sim/episode`: a reset.
    Episode(EpisodeSpec),
    /// `sim/obs`.
    Obs(Box<Observation>),
    /// `sim/cmd`.
    Cmd(Action),
}

/// Where re-simulation first differs from the recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Divergence {
    /// Episode index (0-based, in recording order).
    pub episode: usize,
    /// Control tick of the observation.
    pub tick: u64,
    /// The first field that differs (`joints`, `camera`, `state_hash`, …).
    pub field: String,
    /// sha256 of the recorded field (hex, first 16 digits).
    pub recorded: String,
    /// sha256 of the re-simulated field.
    pub resimulated: String,
}

/// The outcome of a re-simulation.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Verdict {
    /// Episodes re-simulated.
    pub episodes: usize,
    /// Observations compared.
    pub observations: u64,
    /// Commands applied.
    pub commands: u64,
    /// Observations before the first recorded episode, which cannot be re-simulated.
    pub skipped: u64,
    /// Episodes the sim ran in lockstep (every tick driven by a command).
    pub lockstep: usize,
    /// The first difference, if any.
    pub divergence: Option<Divergence>,
}

impl Verdict {
    /// Every compared observation was identical.
    pub fn identical(&self) -> bool {
        self.divergence.is_none()
    }
}

/// Why a recording cannot be re-simulated at all.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum VerifyError {
    /// No `sim/episode` in the recording.
    #[error("the recording holds no sim/episode, so there is nothing to re-simulate from")]
    NoEpisode,
    /// An episode without the sim's settings.
    #[error("episode {0} does not carry the sim's settings (recorded by an older sim?)")]
    NoSettings(usize),
    /// Settings or a scene the sim refuses.
    #[error("episode {episode}: {reason}")]
    BadEpisode {
        /// Episode index.
        episode: usize,
        /// What is wrong.
        reason: String,
    },
    /// An observation refers to a command the recording lacks.
    #[error("episode {episode}, tick {tick}: the sim applied sim/cmd {sender}#{seq}, which is not in the recording")]
    MissingCmd {
        /// Episode index.
        episode: usize,
        /// Tick of the observation.
        tick: u64,
        /// The command's sender.
        sender: String,
        /// Its sequence number.
        seq: u64,
    },
    /// A lockstep episode advanced a tick that no command drove.
    #[error(
        "episode {episode}, tick {tick}: the sim ran in lockstep but advanced without a command"
    )]
    Undriven {
        /// Episode index.
        episode: usize,
        /// Tick of the observation.
        tick: u64,
    },
    /// Observations are missing, so the commands of those ticks are unknown.
    #[error("episode {episode}: observations of ticks {from}..{to} are not in the recording (lost), so the re-simulation cannot go on past tick {from}")]
    MissingObs {
        /// Episode index.
        episode: usize,
        /// First missing tick.
        from: u64,
        /// The tick that came next.
        to: u64,
    },
}

/// Short hex sha256 of a value's JSON.
fn hash<T: Serialize>(v: &T) -> String {
    let bytes = serde_json::to_vec(v).unwrap_or_default();
    Sha256::digest(&bytes)
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The first field (in a fixed order) where two observations differ, with both hashes.
pub fn first_difference(
    recorded: &Observation,
    resim: &Observation,
) -> Option<(&'static str, String, String)> {
    macro_rules! fields {
        ($($f:ident),*) => {
            $(
                let (a, b) = (hash(&recorded.$f), hash(&resim.$f));
                if a != b {
                    return Some((stringify!($f), a, b));
                }
            )*
        };
    }
    fields!(tick, sim_time, joints, ee_pose, ee_yaw, gripper, camera, state_hash);
    None
}

/// Re-simulates `records` (log-time order) and compares every observation.
pub fn verify(records: &[Record]) -> Result<Verdict, VerifyError> {
    // Commands by (source, seq); a sender that restarted numbers again from 0, so the
    // latest one before an observation wins, else the first one after it.
    let mut later: BTreeMap<(String, u64), usize> = BTreeMap::new();
    for (i, r) in records.iter().enumerate().rev() {
        if let Record::Cmd(a) = r {
            later.insert((a.header.source.clone(), a.header.seq), i);
        }
    }
    let mut seen: BTreeMap<(String, u64), usize> = BTreeMap::new();
    let mut verdict = Verdict::default();
    let mut driver: Option<Driver> = None;
    let mut lockstep = false;
    for (i, r) in records.iter().enumerate() {
        match r {
            Record::Cmd(a) => {
                seen.insert((a.header.source.clone(), a.header.seq), i);
            }
            Record::Episode(spec) => {
                let episode = verdict.episodes;
                let cfg: SimConfig = spec.sim.clone().ok_or(VerifyError::NoSettings(episode))?;
                driver =
                    Some(
                        Driver::new(cfg, &spec.scene).map_err(|e| VerifyError::BadEpisode {
                            episode,
                            reason: e.to_string(),
                        })?,
                    );
                verdict.episodes += 1;
                lockstep = spec.clock == Some(Clock::Lockstep);
                verdict.lockstep += lockstep as usize;
            }
            Record::Obs(obs) => {
                let Some(d) = driver.as_mut() else {
                    verdict.skipped += 1;
                    continue;
                };
                let episode = verdict.episodes - 1;
                let next = d.world().tick() + 1;
                if obs.tick != next {
                    return Err(VerifyError::MissingObs {
                        episode,
                        from: next,
                        to: obs.tick,
                    });
                }
                let cmd = match &obs.cmd {
                    None if lockstep => {
                        return Err(VerifyError::Undriven {
                            episode,
                            tick: obs.tick,
                        })
                    }
                    None => None,
                    Some(c) => {
                        let k = (c.source.clone(), c.seq);
                        let at = seen.get(&k).or_else(|| later.get(&k)).copied();
                        match at.map(|j| &records[j]) {
                            Some(Record::Cmd(a)) => Some(a),
                            _ => {
                                return Err(VerifyError::MissingCmd {
                                    episode,
                                    tick: obs.tick,
                                    sender: c.source.clone(),
                                    seq: c.seq,
                                })
                            }
                        }
                    }
                };
                verdict.commands += cmd.is_some() as u64;
                let applied = d.step(cmd);
                let (resim, _) = d.observe(Header::default(), applied);
                verdict.observations += 1;
                if let Some((field, recorded, resimulated)) = first_difference(obs, &resim) {
                    verdict.divergence = Some(Divergence {
                        episode,
                        tick: obs.tick,
                        field: field.to_string(),
                        recorded,
                        resimulated,
                    });
                    return Ok(verdict);
                }
            }
        }
    }
    if verdict.episodes == 0 {
        return Err(VerifyError::NoEpisode);
    }
    Ok(verdict)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sayzen_schemas::SceneSpec;

    /// A wall-clock recording in which every third tick had no command.
    fn recording(ticks: u64) -> Vec<Record> {
        recorded(ticks, Clock::Wall { speed: 1.0 }, 3)
    }

    /// `ticks` ticks under `clock`, tick `t` undriven when `t % every == every - 1`.
    fn recorded(ticks: u64, clock: Clock, every: u64) -> Vec<Record> {
        let scene = SceneSpec {
            objects: vec!["red block".into(), "green bowl".into()],
            seed: 3,
            poses: None,
        };
        let mut d = Driver::new(SimConfig::without_camera(), &scene).unwrap();
        let mut out = vec![Record::Episode(d.episode(Header::new("sim"), clock))];
        for t in 0..ticks {
            let cmd = (t % every != every - 1).then(|| Action {
                header: Header {
                    seq: t,
                    source: "skills/pick".into(),
                    ..Header::new("skills/pick")
                },
                dx: 0.01,
                dz: -0.02,
                suction: t > 4,
                ..Default::default()
            });
            if let Some(c) = &cmd {
                out.push(Record::Cmd(c.clone()));
            }
            let applied = d.step(cmd.as_ref());
            out.push(Record::Obs(Box::new(
                d.observe(Header::new("sim"), applied).0,
            )));
        }
        out
    }

    #[test]
    fn a_faithful_recording_is_identical() {
        let v = verify(&recording(12)).unwrap();
        assert!(v.identical(), "{v:?}");
        assert_eq!((v.episodes, v.observations, v.commands), (1, 12, 8));
    }

    #[test]
    fn a_lockstep_recording_has_a_command_for_every_tick() {
        let v = verify(&recorded(12, Clock::Lockstep, u64::MAX)).unwrap();
        assert!(v.identical(), "{v:?}");
        assert_eq!((v.lockstep, v.observations, v.commands), (1, 12, 12));
        assert_eq!(
            verify(&recorded(12, Clock::Lockstep, 3)),
            Err(VerifyError::Undriven {
                episode: 0,
                tick: 3
            })
        );
    }

    #[test]
    fn a_changed_command_is_found_at_its_tick() {
        let mut rec = recording(12);
        // Change the command applied at tick 5 (the 5th command, seq 4... find it).
        for r in rec.iter_mut() {
            if let Record::Cmd(a) = r {
                if a.header.seq == 6 {
                    a.dx = 0.02;
                }
            }
        }
        let v = verify(&rec).unwrap();
        let d = v.divergence.expect("a divergence");
        assert_eq!(d.tick, 7);
        assert_eq!(d.field, "joints");
    }

    #[test]
    fn a_lost_command_or_observation_is_an_error() {
        let rec = recording(6);
        let no_cmd: Vec<Record> = rec
            .iter()
            .filter(|r| !matches!(r, Record::Cmd(a) if a.header.seq == 3))
            .cloned()
            .collect();
        assert!(matches!(
            verify(&no_cmd),
            Err(VerifyError::MissingCmd { seq: 3, .. })
        ));
        let no_obs: Vec<Record> = rec
            .iter()
            .filter(|r| !matches!(r, Record::Obs(o) if o.tick == 2))
            .cloned()
            .collect();
        assert!(matches!(
            verify(&no_obs),
            Err(VerifyError::MissingObs { from: 2, to: 3, .. })
        ));
        assert_eq!(verify(&[]), Err(VerifyError::NoEpisode));
    }
}
