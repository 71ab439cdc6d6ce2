//! Malformed payloads on every key the sim actor reads are logged, counted in its status,
//! answered with a typed error where a reply is due, and change nothing.

use std::time::Duration;

use sayzen::bus;
use sayzen::net::{Role, ZenohArgs};
use sayzen::sim_actor::SimActorConfig;
use sayzen::stack::{Stack, StackConfig};
use sayzen_schemas::{encode, ActorStatus, EpisodeSpec, Header, SceneSpec, WorldState};
use sayzen_tests::free_port;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_payloads_change_nothing() -> anyhow::Result<()> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let host = ZenohArgs::loopback(&[&endpoint], &[]);
    let keys = host.keys()?;
    let session = host.open(Role::Host).await?;
    let scene = SceneSpec {
        objects: vec!["red block".into(), "green bowl".into()],
        seed: 4,
        poses: None,
    };
    let sim = SimActorConfig {
        scene: scene.clone(),
        clock: sayzen_schemas::vocab::Clock::Wall { speed: 10.0 },
        ..Default::default()
    };
    let stack = Stack::start(
        &session,
        &keys,
        StackConfig {
            sim: Some(sim),
            ..Default::default()
        },
    )
    .await?;

    // A second process-like peer, connected over TCP loopback.
    let client = ZenohArgs::loopback(&[], &[&endpoint])
        .open(Role::Client)
        .await?;
    let before: WorldState = bus::get(&client, &keys.sim_state(), Duration::from_secs(5)).await?;

    let mut wrong_version = sayzen_schemas::Action {
        header: Header::new("t"),
        dz: 0.05,
        ..Default::default()
    };
    wrong_version.header.version = 42;
    let garbage: Vec<Vec<u8>> = vec![
        b"".to_vec(),
        b"{".to_vec(),
        vec![0xff, 0xfe, 0x00],
        br#"{"header":{"version":1}}"#.to_vec(),
        encode(&wrong_version),
        vec![b'7'; 100_000],
    ];
    for g in &garbage {
        client
            .put(keys.sim_cmd(), g.clone())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    for g in &garbage {
        let err = bus::request_raw::<WorldState>(
            &client,
            &keys.sim_reset(),
            g.clone(),
            Duration::from_secs(5),
        )
        .await;
        assert!(err.is_err(), "a malformed reset was accepted");
    }
    // A well-formed reset with a bad scene is refused too.
    let bad_scene = EpisodeSpec::request(
        Header::new("t"),
        SceneSpec {
            objects: vec!["teal block".into()],
            seed: 0,
            poses: None,
        },
    );
    let err = bus::request::<_, WorldState>(
        &client,
        &keys.sim_reset(),
        &bad_scene,
        Duration::from_secs(5),
    )
    .await
    .unwrap_err();
    assert!(err.to_string().contains("teal"), "{err}");

    tokio::time::sleep(Duration::from_millis(300)).await;
    let after: WorldState = bus::get(&client, &keys.sim_state(), Duration::from_secs(5)).await?;
    assert_eq!(after.episode, before.episode, "the episode changed");
    assert!(after.tick > before.tick, "the sim stopped ticking");
    assert_eq!(after.ee_pose, before.ee_pose, "the arm moved");

    let status: ActorStatus =
        bus::get(&client, &keys.actor_status("sim"), Duration::from_secs(5)).await?;
    let refused: u64 = status.malformed.values().sum();
    assert_eq!(refused, 2 * garbage.len() as u64, "{status:?}");
    assert!(status.last_error.is_some());

    let _ = client.close().await;
    stack.stop().await?;
    let _ = session.close().await;
    Ok(())
}
