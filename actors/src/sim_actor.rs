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
    let driver = Driver::new(cfg.sim.clone(), &cfg.scene)?;
    let _token = bus::alive_token(&session, &keys, SIM).await?;
    let obs_pub = bus::publisher(&session, keys.sim_obs()).await?;
    let cmd_sub = bus::subscriber(&session, keys.sim_cmd()).await?;
    let state_q = bus::queryable(&session, keys.sim_state()).await?;
    let reset_q = bus::queryable(&session, keys.sim_reset()).await?;
    let status_q = bus::queryable(&session, keys.actor_status(SIM)).await?;
    let obs_q = bus::queryable(&session, keys.sim_obs()).await?;
    let mut ticker = match cfg.clock {
        Clock::Wall { speed } => {
            let hz = cfg.sim.control_hz * speed.max(1e-3);
            let mut t = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
            t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            Some(t)
        }
        Clock::Lockstep => None,
    };
    let mut me = SimActor {
        session,
        keys,
        cfg,
        driver,
        obs_pub,
        counters: Counters::new(SIM),
        stamps: Stamps::default(),
        latest: None,
        current: None,
    };
    me.publish_episode().await;
    if let Some(tx) = ready {
        let _ = tx.send(());
    }
    tracing::info!(
        "sim ready: {} objects, {:.0} Hz, {}",
        me.driver.world().objects().len(),
        me.cfg.sim.control_hz,
        me.cfg.clock.describe()
    );
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            _ = async { match ticker.as_mut() { Some(t) => { t.tick().await; } None => std::future::pending().await } } => {
                let applied = me.driver.step(me.latest.take().as_ref());
                me.publish_tick(applied).await;
            }
            Ok(sample) = cmd_sub.recv_async() => me.on_cmd(&sample, ticker.is_some()).await,
            Ok(query) = obs_q.recv_async() => me.on_obs_query(&query).await,
            Ok(query) = state_q.recv_async() => {
                me.counters.handled(query.key_expr().as_str());
                let world = me.driver.world();
                let state = world.state(me.stamps.state.next(world.tick(), now_ns()));
                bus::reply(&query, &state).await;
            }
            Ok(query) = reset_q.recv_async() => me.on_reset(&query).await,
            Ok(query) = status_q.recv_async() => {
                bus::reply(&query, &me.counters.status()).await;
            }
        }
    }
    tracing::info!("sim stopped at tick {}", me.driver.world().tick());
    Ok(())
}

/// The sim actor's state between events.
struct SimActor {
    session: Session,
    keys: Keys,
    cfg: SimActorConfig,
    driver: Driver,
    obs_pub: zenoh::pubsub::Publisher<'static>,
    counters: Counters,
    stamps: Stamps,
    /// On the wall clock: the latest command, applied at the next period.
    latest: Option<Action>,
    /// The current tick's observation, once made.
    current: Option<Observation>,
}

impl SimActor {
    /// A `sim/cmd`: kept for the next period on the wall clock (`wall`); in lockstep,
    /// the step it answers, or refused when it answers another tick.
    async fn on_cmd(&mut self, sample: &zenoh::sample::Sample, wall: bool) {
        let key = sample.key_expr().as_str().to_string();
        let a = match decode::<Action>(&key, &sample.payload().to_bytes()) {
            Ok(a) => a,
            Err(err) => return self.counters.malformed(&key, &err),
        };
        if wall {
            self.counters.handled(&key);
            self.latest = Some(a);
            return;
        }
        match self.driver.answer(&a) {
            Ok(applied) => {
                self.counters.handled(&key);
                self.publish_tick(applied).await;
            }
            Err(stale) => self.counters.refused(&key, &stale.to_string()),
        }
    }

    /// A query on `sim/obs`: the current tick's observation.
    async fn on_obs_query(&mut self, query: &zenoh::query::Query) {
        self.counters.handled(query.key_expr().as_str());
        let tick = self.driver.world().tick();
        let obs = match self.current.take().filter(|o| o.tick == tick) {
            Some(o) => o,
            None => {
                let header = self.stamps.reply.next(tick, now_ns());
                self.driver.observe(header, None).0
            }
        };
        bus::reply(query, &obs).await;
        self.current = Some(obs);
    }

    /// `sim/reset`: a new episode, announced; replies with its first state.
    async fn on_reset(&mut self, query: &zenoh::query::Query) {
        let Some(spec) = bus::decode_query::<EpisodeSpec>(query, &mut self.counters).await else {
            return;
        };
        if let Err(err) = self.driver.reset(&spec.scene) {
            return bus::reply_error(query, "refused", &err.to_string()).await;
        }
        self.latest = None;
        self.current = None;
        tracing::info!(
            "reset: {} (seed {})",
            spec.scene.objects.join(", "),
            spec.scene.seed
        );
        self.publish_episode().await;
        let world = self.driver.world();
        publish_viz(&self.session, &self.keys, world, world.render(), now_ns()).await;
        let state = world.state(self.stamps.state.next(world.tick(), now_ns()));
        bus::reply(query, &state).await;
    }

    /// After a step: publishes the tick's `sim/obs` (and `viz/*` when due), and keeps
    /// the observation as the current one.
    async fn publish_tick(&mut self, applied: Option<CmdRef>) {
        let world = self.driver.world();
        let stamp = now_ns();
        let header = self.stamps.obs.next(world.tick(), stamp);
        let (obs, frame) = self.driver.observe(header, applied);
        if let Err(e) = self.obs_pub.put(encode(&obs)).await {
            tracing::warn!("publish sim/obs: {e}");
        }
        if self.cfg.viz_every > 0 && world.tick().is_multiple_of(self.cfg.viz_every) {
            publish_viz(&self.session, &self.keys, world, frame, stamp).await;
        }
        self.current = Some(obs);
    }

    async fn publish_episode(&mut self) {
        let world_tick = self.driver.world().tick();
        let header = self.stamps.episode.next(world_tick, now_ns());
        let spec = self.driver.episode(header, self.cfg.clock);
        if let Err(e) = bus::put(&self.session, &self.keys.sim_episode(), &spec).await {
            tracing::warn!("{e}");
        }
    }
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
