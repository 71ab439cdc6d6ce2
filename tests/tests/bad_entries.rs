//! Bad input at the planner's and the skills' entries, from a client over tcp loopback:
//! empty, huge (1 MB) and non-UTF-8 instructions, truncated JSON, the wrong schema, the
//! wrong version, unknown plan and goal ids. Each gets an error reply, is counted in
//! the actor's status, and the actor keeps serving.

use std::time::Duration;

use sayzen::bus;
use sayzen::cmd::PlannerArgs;
use sayzen::net::{Role, ZenohArgs};
use sayzen::sim_actor::SimActorConfig;
use sayzen::stack::{SkillSource, Stack, StackConfig};
use sayzen_schemas::{
    encode, ActorStatus, AffordanceReply, CancelRequest, GoalReply, Header, InstructReply,
    Instruction, PlanStatus, SkillGoal,
};
use sayzen_tests::free_port;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_errors_are_counted_and_change_nothing() -> anyhow::Result<()> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let host = ZenohArgs::loopback(&[&endpoint], &[]);
    let keys = host.keys()?;
    let session = host.open(Role::Host).await?;
    let (scorer, cfg) = PlannerArgs {
        normalise: "trie".into(),
        ..Default::default()
    }
    .load()?;
    let stack = Stack::start(
        &session,
        &keys,
        StackConfig {
            sim: Some(SimActorConfig::default()),
            skills: vec!["pick", "place"],
            source: SkillSource::Experts,
            recorder: None,
            planner: Some((scorer, cfg)),
        },
    )
    .await?;
    let client = ZenohArgs::loopback(&[], &[&endpoint])
        .open(Role::Client)
        .await?;
    let t = Duration::from_secs(10);
    let ins = |text: String| Instruction {
        header: Header::new("t"),
        text,
        success: vec![],
    };
    let mut old_version = ins("pick up the red block".into());
    old_version.header.version = 0;
    let mut bad_pred = ins("pick up the red block".into());
    bad_pred.success = vec!["levitating(red block)".into()];

    // The planner's instruct entry: every one refused with a reason.
    let bad: Vec<(&str, Vec<u8>)> = vec![
        ("empty", encode(&ins(String::new()))),
        ("blank", encode(&ins("   \n\t ".into()))),
        ("1 MB", encode(&ins("a".repeat(1 << 20)))),
        ("not UTF-8", {
            let mut b = encode(&ins("pick up the XX block".into()));
            let at = b.windows(2).position(|w| w == b"XX").unwrap();
            b[at] = 0xff;
            b[at + 1] = 0xfe;
            b
        }),
        (
            "truncated",
            encode(&ins("pick up the red block".into()))[..20].to_vec(),
        ),
        (
            "wrong schema",
            encode(&CancelRequest {
                header: Header::new("t"),
                id: "x".into(),
            }),
        ),
        ("wrong version", encode(&old_version)),
        ("bad predicate", encode(&bad_pred)),
        ("no payload", Vec::new()),
    ];
    for (what, payload) in &bad {
        let r = bus::request_raw::<InstructReply>(
            &client,
            &keys.planner_instruct(),
            payload.clone(),
            t,
        )
        .await;
        let err = r.expect_err(&format!("a {what} instruction was accepted"));
        assert!(err.to_string().contains("refused"), "{what}: {err}");
    }
    // Unknown plan ids.
    let r = bus::get::<PlanStatus>(&client, &keys.planner_plan("p-nope-1"), t).await;
    assert!(r.unwrap_err().to_string().contains("unknown_plan"));
    let r = bus::request::<_, CancelRequest>(
        &client,
        &keys.planner_cancel(),
        &CancelRequest {
            header: Header::new("t"),
            id: "p-nope-1".into(),
        },
        t,
    )
    .await;
    assert!(r.unwrap_err().to_string().contains("unknown_plan"));
    let status: ActorStatus = bus::get(&client, &keys.actor_status("planner"), t).await?;
    let counted: u64 =
        status.malformed.values().sum::<u64>() + status.refused.values().sum::<u64>();
    assert_eq!(counted, bad.len() as u64 + 2, "{status:?}");
    assert!(status.last_error.is_some());
    let listed: Vec<PlanStatus> = bus::get_all(&client, &keys.planner_plan("*"), t).await?;
    assert!(
        listed.is_empty(),
        "a bad instruction made a plan: {listed:?}"
    );

    // The skills' entries.
    let goal = |text: &str, id: &str| SkillGoal {
        header: Header::new("t"),
        goal_id: id.into(),
        plan_id: "p".into(),
        text: text.into(),
        instance: None,
    };
    for (what, payload) in [
        ("truncated", b"{\"header\":".to_vec()),
        ("not UTF-8", vec![0xff, 0xfe, 0xfd]),
        ("huge", vec![b' '; 9 << 20]),
    ] {
        let r =
            bus::request_raw::<GoalReply>(&client, &keys.skill_goal("pick"), payload.clone(), t)
                .await;
        assert!(r.is_err(), "pick accepted a {what} goal");
        let r = bus::request_raw::<AffordanceReply>(
            &client,
            &keys.skill_affordance("pick"),
            payload,
            t,
        )
        .await;
        assert!(r.is_err(), "pick answered a {what} affordance request");
    }
    for (what, g) in [
        (
            "another skill's text",
            goal("place it in the green bowl", "g1"),
        ),
        ("an empty text", goal("", "g2")),
        (
            "a goal id that is no key chunk",
            goal("pick up the red block", "a/b*"),
        ),
    ] {
        let r: GoalReply = bus::request(&client, &keys.skill_goal("pick"), &g, t).await?;
        assert!(!r.accepted, "pick accepted {what}");
        assert!(r.reason.is_some());
    }
    let r = bus::request::<_, CancelRequest>(
        &client,
        &keys.skill_cancel("pick"),
        &CancelRequest {
            header: Header::new("t"),
            id: "no-such-goal".into(),
        },
        t,
    )
    .await;
    assert!(r.unwrap_err().to_string().contains("unknown_id"));
    let pick: ActorStatus = bus::get(&client, &keys.actor_status("skills-pick"), t).await?;
    let counted: u64 = pick.malformed.values().sum::<u64>() + pick.refused.values().sum::<u64>();
    assert_eq!(counted, 6 + 3 + 1, "{pick:?}");

    // And both still serve: a good instruction is accepted, and cancelled.
    let ok: InstructReply = bus::request(
        &client,
        &keys.planner_instruct(),
        &ins("pick up the red block".into()),
        t,
    )
    .await?;
    let id = ok.plan_id.expect("a plan id");
    let _: CancelRequest = bus::request(
        &client,
        &keys.planner_cancel(),
        &CancelRequest {
            header: Header::new("t"),
            id: id.clone(),
        },
        t,
    )
    .await?;
    let st: PlanStatus = bus::get(&client, &keys.planner_plan(&id), t).await?;
    assert_eq!(st.plan_id, id);
    let good: GoalReply = bus::request(
        &client,
        &keys.skill_goal("pick"),
        &goal("pick up the red block", "g-good"),
        t,
    )
    .await?;
    assert!(good.accepted, "{good:?}");

    let _ = client.close().await;
    stack.stop().await?;
    let _ = session.close().await;
    Ok(())
}
