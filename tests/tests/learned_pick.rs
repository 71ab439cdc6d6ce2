//! The shipped pick policy, as a skill actor over zenoh, picks a block: the goal goes
//! out on `skills/pick/goal`, the policy reads `sim/obs` and sends `sim/cmd` until its
//! terminate head fires, and the sim's `held` predicate says whether it worked. Its
//! learned affordance, asked over zenoh, rates a pick of a block on the table high, and
//! low while another block is held.

use std::time::Duration;

use sayzen::bus;
use sayzen::cmd::policy_dir;
use sayzen::goal_client::send_goal;
use sayzen::net::{Role, ZenohArgs};
use sayzen::sim_actor::SimActorConfig;
use sayzen::stack::{SkillSource, Stack, StackConfig};
use sayzen_schemas::{
    AffordanceReply, AffordanceRequest, EpisodeSpec, Header, Outcome, SceneSpec, WorldState,
};
use sayzen_sim::Predicate;
use sayzen_tests::free_port;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_learned_pick_skill_picks_over_zenoh() -> anyhow::Result<()> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let host = ZenohArgs::loopback(&[&endpoint], &[]);
    let keys = host.keys()?;
    let session = host.open(Role::Host).await?;
    let scene = SceneSpec {
        objects: vec![
            "red block".into(),
            "blue block".into(),
            "yellow block".into(),
            "green bowl".into(),
        ],
        seed: 11,
        // Apart from each other: a pick in an uncluttered scene (the learned value
        // rightly rates a block pressed against another low).
        poses: Some(
            [
                ("red block", [-0.12, 0.05]),
                ("blue block", [0.12, 0.02]),
                ("yellow block", [0.02, 0.16]),
                ("green bowl", [-0.02, -0.1]),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
        ),
    };
    let sim = SimActorConfig {
        scene: scene.clone(),
        ..Default::default()
    };
    let stack = Stack::start(&session, &keys, learned_pick(sim)).await?;
    // The skill runs in its own session, as it would in its own process.
    let client = ZenohArgs::loopback(&[], &[&endpoint])
        .open(Role::Client)
        .await?;
    let spec = EpisodeSpec::request(Header::new("test"), scene);
    let _: WorldState =
        bus::request(&client, &keys.sim_reset(), &spec, Duration::from_secs(5)).await?;
    // Give the skill actor a few observations to answer from.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let values = affordances(
        &client,
        &keys,
        &[
            "pick up the blue block",
            "pick up the red block",
            "place it in the green bowl",
        ],
    )
    .await?;
    assert_eq!(values.len(), 3);
    assert!(values.iter().all(|v| (0.0..=1.0).contains(v)), "{values:?}");
    // (An absent block is not asked: the planner's candidates are the objects of
    // `sim/state`, and the value network is not taught absence; docs/SKILLS.md.)
    assert!(
        values[0] > 0.5 && values[1] > 0.5,
        "blue block {:.3}, red block {:.3}",
        values[0],
        values[1]
    );
    assert_eq!(values[2], 0.0, "a place text is not a pick");
    let mut holding_value = None;
    let mut held = 0;
    for (k, text) in ["pick up the blue block", "pick up the red block"]
        .iter()
        .enumerate()
    {
        let result = send_goal(&client, &keys, "pick", "test", k, text).await?;
        let state: WorldState =
            bus::get(&client, &keys.sim_state(), Duration::from_secs(5)).await?;
        let target = if k == 0 { "blue block" } else { "red block" };
        if result.outcome == Outcome::Succeeded && Predicate::Held(target.into()).holds(&state) {
            held += 1;
            if k == 0 {
                // Holding the blue block, another pick cannot succeed: the value says so.
                tokio::time::sleep(Duration::from_millis(300)).await;
                holding_value = affordances(&client, &keys, &["pick up the red block"])
                    .await?
                    .first()
                    .copied();
            }
        }
        // Put the world back for the next instruction.
        let _: WorldState =
            bus::request(&client, &keys.sim_reset(), &spec, Duration::from_secs(5)).await?;
    }
    stack.stop().await?;
    assert_eq!(
        held, 2,
        "the learned pick held its block in {held} of 2 goals"
    );
    let v = holding_value.unwrap_or(f64::NAN);
    assert!(
        v < 0.5,
        "a pick while holding another block is rated {v:.3}"
    );
    Ok(())
}

/// The sim and the shipped learned pick.
fn learned_pick(sim: SimActorConfig) -> StackConfig {
    StackConfig {
        sim: Some(sim),
        skills: vec!["pick"],
        source: SkillSource::Learned {
            dir: policy_dir(None),
            variant: "film".into(),
        },
        ..Default::default()
    }
}

/// The pick skill's affordance of each of `texts`, asked over zenoh.
async fn affordances(
    client: &zenoh::Session,
    keys: &sayzen_schemas::Keys,
    texts: &[&str],
) -> anyhow::Result<Vec<f64>> {
    let req = AffordanceRequest {
        header: Header::new("test"),
        candidates: texts.iter().map(|t| t.to_string()).collect(),
    };
    let reply: AffordanceReply = bus::request(
        client,
        &keys.skill_affordance("pick"),
        &req,
        Duration::from_secs(10),
    )
    .await?;
    Ok(reply.values)
}

/// A sim whose camera is not the one the shipped policy learned from is refused before
/// any actor starts, naming both cameras.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sim_with_another_camera_is_refused() -> anyhow::Result<()> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let host = ZenohArgs::loopback(&[&endpoint], &[]);
    let keys = host.keys()?;
    let session = host.open(Role::Host).await?;
    let mut sim = SimActorConfig::default();
    if let Some(camera) = sim.sim.camera.as_mut() {
        camera.fov_y_deg = 60.0;
    }
    let started = Stack::start(&session, &keys, learned_pick(sim)).await;
    let Err(e) = started else {
        anyhow::bail!("a stack started with a camera the policy never saw");
    };
    let msg = e.to_string();
    assert!(
        msg.contains("the sim renders 64×64 px, 60° field of view"),
        "{msg}"
    );
    assert!(msg.contains("cannot use the pick policy"), "{msg}");
    Ok(())
}
