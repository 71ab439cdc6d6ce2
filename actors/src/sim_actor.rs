//! The sim actor: owns a `sayzen_sim::World` and nothing else. Every control tick it
//! applies the latest `sim/cmd`, steps, and publishes `sim/obs` and the `viz/*` views;
//! it answers `sim/state`, `sim/reset` and `status/sim`.

use std::time::Duration;

use anyhow::Result;
use sayzen_schemas::vocab::SIM;
use sayzen_schemas::{decode, encode, Action, EpisodeSpec, Header, Keys, SceneSpec, Stamper};
use sayzen_sim::{viz, Driver, Frame, SimConfig, World};
use tokio::sync::watch;
use zenoh::Session;

use crate::bus::{self, now_ns, Counters};

/// How the sim actor runs.
#[derive(Clone, Debug)]
pub struct SimActorConfig {
    /// The world's settings.
    pub sim: SimConfig,
    /// The episode to start with.
    pub scene: SceneSpec,
    /// Wall-clock speed: 1.0 is real time, 4.0 four times faster.
    pub speed: f64,
    /// Publish `viz/*` every this many ticks (0: never).
    pub viz_every: u64,
}

impl Default for SimActorConfig {
    fn default() -> Self {
        SimActorConfig {
            sim: SimConfig::default(),
            scene: SceneSpec {
                objects: vec!["red block".into(), "green bowl".into()],
                seed: 0,
                poses: None,
            },
            speed: 1.0,
            viz_every: 1,
        }
    }
}

/// Runs the sim actor on `session` until `shutdown` turns true.
pub async fn run(
    session: Session,
    keys: Keys,
    cfg: SimActorConfig,
    mut shutdown: watch::Receiver<bool>,
    ready: Option<tokio::sync::oneshot::Sender<()>>,
) -> Result<()> {
    let mut driver = Driver::new(cfg.sim.clone(), &cfg.scene)?;
    let _token = bus::alive_token(&session, &keys, SIM).await?;
    let obs_pub = bus::publisher(&session, keys.sim_obs()).await?;
    let cmd_sub = bus::subscriber(&session, keys.sim_cmd()).await?;
    let state_q = bus::queryable(&session, keys.sim_state()).await?;
    let reset_q = bus::queryable(&session, keys.sim_reset()).await?;
    let status_q = bus::queryable(&session, keys.actor_status(SIM)).await?;

    let mut counters = Counters::new(SIM);
    let mut obs_stamp = Stamper::new(SIM);
    let mut episode_stamp = Stamper::new(SIM);
    let mut state_stamp = Stamper::new(SIM);
    let mut latest: Option<Action> = None;
    let period = Duration::from_secs_f64(1.0 / (cfg.sim.control_hz * cfg.speed.max(1e-3)));
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);

    publish_episode(&session, &keys, &driver, &mut episode_stamp).await;
    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    tracing::info!(
        "sim ready: {} objects, {:.0} Hz",
        driver.world().objects().len(),
        cfg.sim.control_hz
    );
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            _ = ticker.tick() => {
                let applied = driver.step(latest.take().as_ref());
                let world = driver.world();
                let stamp = now_ns();
                let (obs, frame) = driver.observe(obs_stamp.next(world.tick(), stamp), applied);
                if let Err(e) = obs_pub.put(encode(&obs)).await {
                    tracing::warn!("publish sim/obs: {e}");
                }
                if cfg.viz_every > 0 && world.tick() % cfg.viz_every == 0 {
                    publish_viz(&session, &keys, world, frame, stamp).await;
                }
            }
            Ok(sample) = cmd_sub.recv_async() => {
                let key = sample.key_expr().as_str().to_string();
                match decode::<Action>(&key, &sample.payload().to_bytes()) {
                    Ok(a) => { counters.handled(&key); latest = Some(a); }
                    Err(err) => counters.malformed(&key, &err),
                }
            }
            Ok(query) = state_q.recv_async() => {
                counters.handled(query.key_expr().as_str());
                let world = driver.world();
                let state = world.state(state_stamp.next(world.tick(), now_ns()));
                bus::reply(&query, &state).await;
            }
            Ok(query) = reset_q.recv_async() => {
                let Some(spec) = bus::decode_query::<EpisodeSpec>(&query, &mut counters).await else { continue };
                match driver.reset(&spec.scene) {
                    Ok(()) => {
                        latest = None;
                        tracing::info!("reset: {} (seed {})", spec.scene.objects.join(", "), spec.scene.seed);
                        publish_episode(&session, &keys, &driver, &mut episode_stamp).await;
                        let world = driver.world();
                        publish_viz(&session, &keys, world, world.render(), now_ns()).await;
                        let state = world.state(state_stamp.next(world.tick(), now_ns()));
                        bus::reply(&query, &state).await;
                    }
                    Err(err) => bus::reply_error(&query, "refused", &err.to_string()).await,
                }
            }
            Ok(query) = status_q.recv_async() => {
                bus::reply(&query, &counters.status()).await;
            }
        }
    }
    tracing::info!("sim stopped at tick {}", driver.world().tick());
    Ok(())
}

async fn publish_episode(session: &Session, keys: &Keys, driver: &Driver, stamp: &mut Stamper) {
    let spec = driver.episode(stamp.next(driver.world().tick(), now_ns()));
    if let Err(e) = bus::put(session, &keys.sim_episode(), &spec).await {
        tracing::warn!("{e}");
    }
}

async fn publish_viz(
    session: &Session,
    keys: &Keys,
    world: &World,
    frame: Option<Frame>,
    stamp: u64,
) {
    let puts = [
        (
            keys.viz_scene(),
            serde_json::to_vec(&viz::scene_update(world, stamp)),
        ),
        (
            keys.viz_tf(),
            serde_json::to_vec(&viz::frame_transforms(world, stamp)),
        ),
    ];
    for (key, bytes) in puts {
        if let Ok(bytes) = bytes {
            if let Err(e) = bus::put_bytes(session, &key, bytes).await {
                tracing::warn!("publish {key}: {e}");
            }
        }
    }
    if let Some(frame) = frame {
        if let Ok(bytes) = serde_json::to_vec(&viz::raw_image(&frame, stamp)) {
            if let Err(e) = bus::put_bytes(session, &keys.viz_camera(), bytes).await {
                tracing::warn!("publish viz/camera: {e}");
            }
        }
    }
}

/// A header from the CLI.
pub fn cli_header() -> Header {
    Header::new("cli")
}
