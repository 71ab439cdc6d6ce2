//! The sim actor: owns a `sayzen_sim::World` and nothing else. In lockstep (the default)
//! a tick is driven by the `sim/cmd` that answers the current observation
//! ([`Driver::answer`]); on the wall clock every period applies the latest `sim/cmd`.
//! After each step it publishes `sim/obs` and the `viz/*` views. It answers `sim/state`,
//! `sim/reset`, `status/sim`, and a query on `sim/obs` with the current observation
//! (what a skill starts a goal from).

use std::time::Duration;

use anyhow::Result;
use sayzen_schemas::vocab::{Clock, SIM};
use sayzen_schemas::{
    decode, encode, Action, CmdRef, EpisodeSpec, Header, Keys, Observation, SceneSpec, Stamper,
};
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
    /// What advances the ticks.
    pub clock: Clock,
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
            clock: Clock::Lockstep,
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

    let obs_q = bus::queryable(&session, keys.sim_obs()).await?;
    let mut counters = Counters::new(SIM);
    let mut stamps = Stamps::default();
    let mut latest: Option<Action> = None;
    let mut current: Option<Observation> = None;
    let mut ticker = match cfg.clock {
        Clock::Wall { speed } => {
            let hz = cfg.sim.control_hz * speed.max(1e-3);
            let mut t = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
            t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            Some(t)
        }
        Clock::Lockstep => None,
    };

    publish_episode(&session, &keys, &driver, cfg.clock, &mut stamps.episode).await;
    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    tracing::info!(
        "sim ready: {} objects, {:.0} Hz, {}",
        driver.world().objects().len(),
        cfg.sim.control_hz,
        cfg.clock.describe()
    );
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            _ = async { match ticker.as_mut() { Some(t) => { t.tick().await; } None => std::future::pending().await } } => {
                let applied = driver.step(latest.take().as_ref());
                current = Some(publish_tick(&session, &keys, &cfg, &driver, applied, &obs_pub, &mut stamps).await);
            }
            Ok(sample) = cmd_sub.recv_async() => {
                let key = sample.key_expr().as_str().to_string();
                let a = match decode::<Action>(&key, &sample.payload().to_bytes()) {
                    Ok(a) => a,
                    Err(err) => { counters.malformed(&key, &err); continue }
                };
                if ticker.is_some() {
                    counters.handled(&key);
                    latest = Some(a);
                    continue;
                }
                match driver.answer(&a) {
                    Ok(applied) => {
                        counters.handled(&key);
                        current = Some(publish_tick(&session, &keys, &cfg, &driver, applied, &obs_pub, &mut stamps).await);
                    }
                    Err(stale) => counters.refused(&key, &stale.to_string()),
                }
            }
            Ok(query) = obs_q.recv_async() => {
                counters.handled(query.key_expr().as_str());
                let tick = driver.world().tick();
                let obs = match current.take().filter(|o| o.tick == tick) {
                    Some(o) => o,
                    None => driver.observe(stamps.reply.next(tick, now_ns()), None).0,
                };
                bus::reply(&query, &obs).await;
                current = Some(obs);
            }
            Ok(query) = state_q.recv_async() => {
                counters.handled(query.key_expr().as_str());
                let world = driver.world();
                let state = world.state(stamps.state.next(world.tick(), now_ns()));
                bus::reply(&query, &state).await;
            }
            Ok(query) = reset_q.recv_async() => {
                let Some(spec) = bus::decode_query::<EpisodeSpec>(&query, &mut counters).await else { continue };
                match driver.reset(&spec.scene) {
                    Ok(()) => {
                        latest = None;
                        current = None;
                        tracing::info!("reset: {} (seed {})", spec.scene.objects.join(", "), spec.scene.seed);
                        publish_episode(&session, &keys, &driver, cfg.clock, &mut stamps.episode).await;
                        let world = driver.world();
                        publish_viz(&session, &keys, world, world.render(), now_ns()).await;
                        let state = world.state(stamps.state.next(world.tick(), now_ns()));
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

/// The sim's header stampers, one per kind of message.
struct Stamps {
    obs: Stamper,
    episode: Stamper,
    state: Stamper,
    reply: Stamper,
}

impl Default for Stamps {
    fn default() -> Self {
        Stamps {
            obs: Stamper::new(SIM),
            episode: Stamper::new(SIM),
            state: Stamper::new(SIM),
            reply: Stamper::new(SIM),
        }
    }
}

/// After a step: publishes the tick's `sim/obs` (and `viz/*` when due); returns the
/// observation.
async fn publish_tick(
    session: &Session,
    keys: &Keys,
    cfg: &SimActorConfig,
    driver: &Driver,
    applied: Option<CmdRef>,
    obs_pub: &zenoh::pubsub::Publisher<'static>,
    stamps: &mut Stamps,
) -> Observation {
    let world = driver.world();
    let stamp = now_ns();
    let (obs, frame) = driver.observe(stamps.obs.next(world.tick(), stamp), applied);
    if let Err(e) = obs_pub.put(encode(&obs)).await {
        tracing::warn!("publish sim/obs: {e}");
    }
    if cfg.viz_every > 0 && world.tick().is_multiple_of(cfg.viz_every) {
        publish_viz(session, keys, world, frame, stamp).await;
    }
    obs
}

async fn publish_episode(
    session: &Session,
    keys: &Keys,
    driver: &Driver,
    clock: Clock,
    stamp: &mut Stamper,
) {
    let spec = driver.episode(stamp.next(driver.world().tick(), now_ns()), clock);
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
