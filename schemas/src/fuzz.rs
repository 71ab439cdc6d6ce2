//! A structure-aware fuzzer of the decoders: a valid encoding of every message type,
//! mutated (bytes flipped, inserted, deleted, runs duplicated, cut short), decoded as its
//! type and as every other. A decoder must return `Ok` or a `DecodeError`, never panic.
//! Seeded, so a run can be repeated. `cargo run --release -p sayzen-schemas --example
//! fuzz -- 1000000` runs a million inputs per type; a test runs a short one.

use crate::*;

/// A valid encoding of every message type, by schema name.
pub fn samples() -> Vec<(&'static str, Vec<u8>)> {
    let mut all = sim_samples();
    all.extend(skill_samples());
    all.extend(planner_samples());
    all.extend(other_samples());
    all
}

fn h() -> Header {
    Header {
        seq: 7,
        tick: 42,
        stamp_ns: 1_800_000_000_000_000_000,
        plan: Some("p1".into()),
        goal: Some("p1-0".into()),
        ..Header::new("fuzz")
    }
}

fn one<T: Message>(v: T) -> (&'static str, Vec<u8>) {
    (T::NAME, encode(&v))
}

macro_rules! enc {
    ($($v:expr),* $(,)?) => { vec![$(one($v)),*] };
}

fn sim_samples() -> Vec<(&'static str, Vec<u8>)> {
    enc![
        Observation {
            header: h(),
            tick: 3,
            joints: JointState {
                names: vec!["shoulder_pan".into()],
                position: vec![0.1],
                velocity: vec![0.0],
            },
            camera: Some(CameraImage {
                width: 1,
                height: 1,
                rgb: "AAAA".into(),
                depth: "AAAAAA==".into(),
            }),
            cmd: Some(CmdRef {
                source: "skills/pick".into(),
                seq: 2
            }),
            state_hash: "ab".repeat(32),
            ..Default::default()
        },
        Action {
            header: h(),
            dx: 0.01,
            suction: true,
            ..Default::default()
        },
        WorldState {
            header: h(),
            objects: vec![ObjectState {
                name: "red block".into(),
                kind: ObjectKind::Block,
                color: "red".into(),
                pose: Pose::default(),
            }],
            held: Some("red block".into()),
            ..Default::default()
        },
        EpisodeSpec {
            sim: Some(crate::vocab::SimSettings::without_camera()),
            build: Some("sayzen 0.1.0".into()),
            clock: Some(crate::vocab::Clock::Wall { speed: 5.0 }),
            ..EpisodeSpec::request(
                h(),
                SceneSpec {
                    objects: vec!["red block".into()],
                    seed: 1,
                    poses: None
                }
            )
        },
    ]
}

fn skill_samples() -> Vec<(&'static str, Vec<u8>)> {
    enc![
        SkillSpec {
            header: h(),
            name: "pick".into(),
            templates: vec!["pick up the {}".into()],
            args: vec![ArgKind::Block]
        },
        AffordanceRequest {
            header: h(),
            candidates: vec!["pick up the red block".into()]
        },
        AffordanceReply {
            header: h(),
            values: vec![0.5]
        },
        SkillGoal {
            header: h(),
            goal_id: "g".into(),
            plan_id: "p".into(),
            text: "pick up the red block".into(),
            instance: Some("i".into())
        },
        GoalReply {
            header: h(),
            goal_id: "g".into(),
            accepted: false,
            reason: Some("busy".into()),
            instance: Some("z".into())
        },
        SkillFeedback {
            header: h(),
            ..Default::default()
        },
        SkillResult {
            header: h(),
            ..Default::default()
        },
    ]
}

fn planner_samples() -> Vec<(&'static str, Vec<u8>)> {
    let step = PlanStep {
        text: "pick up the red block".into(),
        candidates: vec![ScoredCandidate {
            text: "pick up the red block".into(),
            llm_logprob: -1.5,
            llm_prob: 0.6,
            affordance: 0.9,
            score: 0.54,
        }],
        outcome: Some(Outcome::Succeeded),
        goal_id: Some("p1-0".into()),
    };
    enc![
        CancelRequest {
            header: h(),
            id: "p1".into()
        },
        AnswerRequest {
            header: h(),
            plan_id: "p1".into(),
            option: Some(2)
        },
        Instruction {
            header: h(),
            text: "put the blue block in the green bowl".into(),
            success: vec!["in(blue block, green bowl)".into()]
        },
        InstructReply {
            header: h(),
            plan_id: Some("p1".into()),
            reason: None
        },
        PlanStatus {
            header: h(),
            plan_id: "p1".into(),
            instruction: "x".into(),
            state: PlanState::Executing { step: 1 },
            steps: vec![step.clone()]
        },
        PlanEvent {
            header: h(),
            plan_id: "p1".into(),
            kind: PlanEventKind::StepChosen {
                step,
                history: vec!["a".into()],
                scene: vec!["red block".into()],
                done_ruled_out: true
            }
        },
    ]
}

fn other_samples() -> Vec<(&'static str, Vec<u8>)> {
    enc![
        RecorderStatus {
            header: h(),
            ..Default::default()
        },
        ActorStatus {
            header: h(),
            ..Default::default()
        },
        ErrorReply {
            header: h(),
            code: "malformed".into(),
            message: "x".into()
        },
        ReplayControl {
            header: h(),
            command: ReplayCommand::Seek { seconds: 1.5 }
        },
        ReplayStatus {
            header: h(),
            ..Default::default()
        },
    ]
}

/// SplitMix64: a small seeded generator (also the crash test's).
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Bytes that JSON and our types care about, for insertions and flips.
const INTERESTING: &[u8] = b"{}[]\":,0123456789.-+eE \\ntrufalsn\x00\xff\xc3\x28";

/// One to four random edits of `seed_bytes`.
pub fn mutate(seed_bytes: &[u8], rng: &mut u64) -> Vec<u8> {
    let mut b = seed_bytes.to_vec();
    for _ in 0..1 + splitmix64(rng) % 4 {
        let n = b.len().max(1);
        let at = (splitmix64(rng) as usize) % n;
        let pick = |rng: &mut u64| -> u8 {
            if splitmix64(rng).is_multiple_of(2) {
                INTERESTING[(splitmix64(rng) as usize) % INTERESTING.len()]
            } else {
                splitmix64(rng) as u8
            }
        };
        match splitmix64(rng) % 6 {
            0 if !b.is_empty() => b[at] = pick(rng),
            1 => b.insert(at.min(b.len()), pick(rng)),
            2 if !b.is_empty() => {
                b.remove(at);
            }
            3 => b.truncate(at),
            4 if !b.is_empty() => {
                let end = (at + 1 + (splitmix64(rng) as usize) % 16).min(b.len());
                let run = b[at..end].to_vec();
                let to = (splitmix64(rng) as usize) % (b.len() + 1);
                b.splice(to..to, run);
            }
            _ => {
                // A number replaced by an extreme one.
                let extremes: [&[u8]; 4] = [b"1e309", b"-0", b"18446744073709551616", b"NaN"];
                let e = extremes[(splitmix64(rng) as usize) % extremes.len()];
                b.splice(at.min(b.len())..at.min(b.len()), e.iter().copied());
            }
        }
    }
    b
}

/// Decodes `bytes` as every message type; true if `as_name`'s decoder accepted it.
pub fn decode_all(bytes: &[u8], as_name: &str) -> bool {
    let mut accepted = false;
    macro_rules! all {
        ($($t:ident => $name:literal),* $(,)?) => {$(
            let ok = decode::<$t>("fuzz", bytes).is_ok();
            if $name == as_name { accepted = ok; }
        )*};
    }
    crate::messages::with_messages!(all);
    accepted
}

/// What a run found for one type.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FuzzCount {
    /// Schema name.
    pub name: &'static str,
    /// Inputs tried.
    pub inputs: u64,
    /// Inputs its own decoder accepted (a mutation can leave valid JSON).
    pub accepted: u64,
}

/// `n` mutated inputs per type from `seed`; panics propagate (the caller catches them).
pub fn run(n: u64, seed: u64) -> Vec<FuzzCount> {
    let mut rng = seed;
    samples()
        .into_iter()
        .map(|(name, bytes)| {
            let mut c = FuzzCount {
                name,
                inputs: 0,
                accepted: 0,
            };
            for _ in 0..n {
                let m = mutate(&bytes, &mut rng);
                c.accepted += decode_all(&m, name) as u64;
                c.inputs += 1;
            }
            c
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sample_is_valid_and_mutations_never_panic() {
        let s = samples();
        assert_eq!(
            s.len(),
            all_schemas().len(),
            "a sample of every message type"
        );
        for (name, bytes) in &s {
            assert!(decode_all(bytes, name), "{name}'s sample does not decode");
        }
        for c in run(2_000, 2026) {
            assert_eq!(c.inputs, 2_000);
            assert!(
                c.accepted < c.inputs,
                "{}: every mutation accepted?",
                c.name
            );
        }
    }
}
