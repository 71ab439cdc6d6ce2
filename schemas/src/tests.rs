//! Property tests: every message type round-trips, and no byte string makes a decoder panic.

use proptest::prelude::*;

use crate::*;

fn header() -> impl Strategy<Value = Header> {
    (
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        "[a-z/]{0,12}",
        proptest::option::of("[a-z0-9-]{1,8}"),
        proptest::option::of("[a-z0-9-]{1,8}"),
    )
        .prop_map(|(seq, tick, stamp_ns, source, plan, goal)| Header {
            version: SCHEMA_VERSION,
            seq,
            tick,
            stamp_ns,
            source,
            plan,
            goal,
        })
}

fn finite() -> impl Strategy<Value = f64> {
    -1e6f64..1e6
}

fn pose() -> impl Strategy<Value = Pose> {
    (
        prop::array::uniform3(finite()),
        prop::array::uniform4(finite()),
    )
        .prop_map(|(position, orientation)| Pose {
            position,
            orientation,
        })
}

fn text() -> impl Strategy<Value = String> {
    "\\PC{0,24}"
}

fn round_trip<T: Message + PartialEq + std::fmt::Debug>(msg: T) {
    let bytes = encode(&msg);
    let back: T = decode("test/key", &bytes).expect("decodes what it encoded");
    assert_eq!(back, msg);
}

proptest! {
    #[test]
    fn observation_round_trips(h in header(), tick in any::<u64>(), t in finite(), p in pose(),
                               q in prop::collection::vec(finite(), 6), suction in any::<bool>(),
                               holding in proptest::option::of(text()), cam in any::<bool>()) {
        round_trip(Observation {
            header: h, tick, sim_time: t,
            joints: JointState { names: vec!["j0".into(); 6], position: q.clone(), velocity: q },
            ee_pose: p, ee_yaw: t,
            gripper: GripperState { suction, holding },
            camera: cam.then(|| CameraImage { width: 2, height: 1, rgb: "AAAAAAAA".into(), depth: "AAAAAAAAAAA=".into() }),
            cmd: cam.then(|| CmdRef { source: "skills/pick".into(), seq: tick }),
            state_hash: "ab".repeat(32),
        });
    }

    #[test]
    fn action_round_trips(h in header(), d in prop::array::uniform4(finite()), suction in any::<bool>()) {
        round_trip(Action { header: h, dx: d[0], dy: d[1], dz: d[2], dyaw: d[3], suction });
    }

    #[test]
    fn world_state_round_trips(h in header(), tick in any::<u64>(), names in prop::collection::vec(text(), 0..5),
                               p in pose(), seed in any::<u64>(), held in proptest::option::of(text())) {
        let objects = names.iter().map(|n| ObjectState { name: n.clone(), kind: ObjectKind::Block, color: "red".into(), pose: p }).collect();
        round_trip(WorldState { header: h, tick, objects, held, ee_pose: p,
            episode: Some(SceneSpec { objects: names, seed, poses: None }), state_hash: "ab".into() });
    }

    #[test]
    fn episode_round_trips(h in header(), names in prop::collection::vec(text(), 0..5), seed in any::<u64>(), xy in prop::array::uniform2(finite())) {
        let poses = names.first().map(|n| [(n.clone(), xy)].into_iter().collect());
        round_trip(EpisodeSpec::request(h, SceneSpec { objects: names, seed, poses }));
    }

    #[test]
    fn skill_messages_round_trip(h in header(), a in text(), b in text(), n in any::<u64>(), v in prop::collection::vec(0.0f64..1.0, 0..8), ok in any::<bool>()) {
        round_trip(SkillSpec { header: h.clone(), name: a.clone(), templates: vec![b.clone()], args: vec![ArgKind::Block, ArgKind::Zone] });
        round_trip(AffordanceRequest { header: h.clone(), candidates: vec![a.clone(), b.clone()] });
        round_trip(AffordanceReply { header: h.clone(), values: v });
        round_trip(SkillGoal { header: h.clone(), goal_id: a.clone(), plan_id: b.clone(), text: a.clone(), instance: Some(b.clone()) });
        round_trip(GoalReply { header: h.clone(), goal_id: a.clone(), accepted: ok, reason: ok.then(|| b.clone()), instance: ok.then(|| a.clone()) });
        round_trip(SkillFeedback { header: h.clone(), goal_id: a.clone(), ticks: n, phase: b.clone() });
        round_trip(SkillResult { header: h.clone(), goal_id: a.clone(), outcome: Outcome::Cancelled, ticks: n, reason: b.clone() });
        round_trip(CancelRequest { header: h.clone(), id: a.clone() });
        round_trip(AnswerRequest { header: h.clone(), plan_id: a.clone(), option: ok.then_some(n as usize) });
        round_trip(ErrorReply { header: h, code: a, message: b });
    }

    #[test]
    fn planner_messages_round_trip(h in header(), a in text(), b in text(), x in finite(), k in 0usize..9) {
        let cand = ScoredCandidate { text: a.clone(), llm_logprob: x, llm_prob: 0.5, affordance: 0.25, score: x };
        let step = PlanStep { text: b.clone(), candidates: vec![cand], outcome: Some(Outcome::Failed), goal_id: None };
        round_trip(Instruction { header: h.clone(), text: a.clone(), success: vec![b.clone()] });
        round_trip(InstructReply { header: h.clone(), plan_id: Some(a.clone()), reason: None });
        round_trip(PlanStatus { header: h.clone(), plan_id: a.clone(), instruction: b.clone(),
            state: PlanState::Executing { step: k }, steps: vec![step.clone()] });
        for kind in [PlanEventKind::StepChosen { step, history: vec![a.clone()], scene: vec![a.clone()], done_ruled_out: k % 2 == 0 }, PlanEventKind::PlanStarted { instruction: a.clone(), scoring: ScoringInfo { model: a.clone(), model_sha256: "00".into(), normalise: "trie".into(), affordances: true, choose: "descend".into(), adapter: a.clone(), adapter_sha256: "01".into(), format: "scene-1".into(), kernel: "f32".into(), conformal_qhat: Some(0.5) } }, PlanEventKind::Question { step: k, history: vec![a.clone()], question: b.clone(), options: vec![a.clone(), b.clone()] }, PlanEventKind::Answered { option: Some(a.clone()) }, PlanEventKind::StepStarted { index: k, goal_id: a.clone(), instance: Some(a.clone()) },
                     PlanEventKind::StepFinished { index: k, outcome: Outcome::Succeeded, reason: None },
                     PlanEventKind::PlanDone { state: PlanState::Failed { reason: b.clone() } }] {
            round_trip(PlanEvent { header: h.clone(), plan_id: a.clone(), kind });
        }
    }

    #[test]
    fn status_messages_round_trip(h in header(), a in text(), n in any::<u64>()) {
        round_trip(RecorderStatus { header: h.clone(), path: a.clone(),
            channels: vec![ChannelStats { topic: a.clone(), schema: a.clone(), messages: n, bytes: n, gaps: n }], malformed: n });
        round_trip(ActorStatus { header: h, actor: a.clone(), handled: [(a.clone(), n)].into_iter().collect(),
            malformed: Default::default(), refused: [(a.clone(), n)].into_iter().collect(), last_error: Some(a) });
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        macro_rules! all {
            ($($t:ident => $name:literal),* $(,)?) => { $( let _ = decode::<$t>($name, &bytes); )* }
        }
        crate::messages::with_messages!(all);
    }

    #[test]
    fn mangled_json_never_panics(cut in 0usize..200, flip in 0usize..200, byte in any::<u8>()) {
        let mut bytes = encode(&Action { header: Header::new("t"), dx: 0.1, ..Default::default() });
        if flip < bytes.len() { bytes[flip] = byte; }
        bytes.truncate(cut);
        let _ = decode::<Action>("fuzz", &bytes);
    }
}

#[test]
fn wrong_version_is_a_typed_error_naming_the_key() {
    let mut msg = Action {
        header: Header::new("t"),
        ..Default::default()
    };
    msg.header.version = 99;
    let err = decode::<Action>("sayzen/bot/sim/cmd", &encode(&msg)).unwrap_err();
    assert!(
        matches!(err, DecodeError::Version { found: 99, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("sayzen/bot/sim/cmd"));
}

#[test]
fn wrong_version_with_another_shape_still_says_version() {
    let bytes = br#"{"header":{"version":7},"shape":"changed"}"#;
    let err = decode::<Action>("k", bytes).unwrap_err();
    assert!(
        matches!(err, DecodeError::Version { found: 7, .. }),
        "{err:?}"
    );
}

#[test]
fn malformed_payload_names_key_and_schema() {
    let err = decode::<Observation>("sayzen/bot/sim/obs", b"{\"header\": 3").unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("sayzen/bot/sim/obs") && text.contains("sayzen.Observation"),
        "{text}"
    );
    let err = decode::<Action>("k", &[0xff, 0xfe]).unwrap_err();
    assert!(matches!(err, DecodeError::Malformed { .. }));
}

#[test]
fn every_schema_is_json_with_a_title() {
    for (name, text) in all_schemas() {
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(v.get("title").is_some(), "{name} has no title");
    }
    for name in [
        "foxglove.SceneUpdate",
        "foxglove.FrameTransforms",
        "foxglove.RawImage",
        "foxglove.Log",
    ] {
        let v: serde_json::Value = serde_json::from_str(&schema_text(name).unwrap()).unwrap();
        assert_eq!(v["title"], name);
    }
}
