//! The bus, measured in one process over tcp loopback.
//!
//! 1. `sim/obs` → `sim/cmd` round trip: one session plays the sim (stamps and encodes a
//!    real `Observation` with its 64×64 RGB-D image, publishes `sim/obs`, waits for
//!    `sim/cmd`, decodes the `Action`); the other plays a skill (decodes the observation,
//!    answers with an encoded `Action`). Beside it, in the same run and interleaved, a bare
//!    zenoh ping-pong of the same bytes (the encoded observation out, the encoded action
//!    back) with no encoding or decoding.
//! 2. The recorder actor under 10 channels × 1 kHz for `--seconds` (default 30): messages
//!    published, recorded, and sequence gaps.
//!
//! `cargo bench -p sayzen --bench bus [-- --quick] [-- --seconds N]`

use std::time::{Duration, Instant};

use sayzen::net::{Role, ZenohArgs};
use sayzen::recorder_actor::{self, RecorderActorConfig};
use sayzen_schemas::{decode, encode, Action, Header, Keys, Observation, Stamper};
use sayzen_sim::{SimConfig, World};
use tokio::sync::watch;
use zenoh::Session;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

async fn pair() -> (Session, Session, u16) {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let a = ZenohArgs::loopback(&[&endpoint], &[])
        .open(Role::Host)
        .await
        .expect("session a");
    let b = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[&endpoint])
        .open(Role::Member)
        .await
        .expect("session b");
    tokio::time::sleep(Duration::from_millis(500)).await;
    (a, b, port)
}

fn observation() -> Observation {
    let scene = sayzen_schemas::SceneSpec {
        objects: ["blue block", "red block", "green bowl"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        seed: 1,
        poses: None,
    };
    let mut world = World::new(SimConfig::default(), &scene).expect("scene");
    world.step(&Action::default());
    world.observe(Header::new("sim"))
}

fn action(goal: Option<String>, seq: u64) -> Action {
    let mut header = Header::new("skills/pick");
    header.seq = seq;
    header.goal = goal;
    Action {
        header,
        dx: 0.01,
        dy: -0.02,
        dz: 0.0,
        dyaw: 0.1,
        suction: true,
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

async fn round_trips(quick: bool) {
    let (a, b, _) = pair().await;
    let keys = Keys::new("bot").unwrap();
    let mut obs = observation();
    let obs_bytes = encode(&obs);
    let act_bytes = encode(&action(Some("g-1".into()), 0));

    // The skill side, sayzen path: decode the observation, answer with an action.
    let obs_sub = b.declare_subscriber(keys.sim_obs()).await.unwrap();
    let cmd_pub = sayzen::bus::publisher(&b, keys.sim_cmd()).await.unwrap();
    let skill = tokio::spawn(async move {
        let mut seq = 0;
        while let Ok(sample) = obs_sub.recv_async().await {
            let key = sample.key_expr().as_str().to_string();
            let Ok(o) = decode::<Observation>(&key, &sample.payload().to_bytes()) else {
                continue;
            };
            let a = action(Some(format!("g-{}", o.tick)), seq);
            seq += 1;
            if cmd_pub.put(encode(&a)).await.is_err() {
                break;
            }
        }
    });
    // The skill side, bare path: answer the same bytes back without looking.
    let ping_sub = b.declare_subscriber("bench/ping").await.unwrap();
    let pong_pub = sayzen::bus::publisher(&b, "bench/pong".into())
        .await
        .unwrap();
    let back = act_bytes.clone();
    let echo = tokio::spawn(async move {
        while let Ok(_sample) = ping_sub.recv_async().await {
            if pong_pub.put(back.clone()).await.is_err() {
                break;
            }
        }
    });

    let obs_pub = sayzen::bus::publisher(&a, keys.sim_obs()).await.unwrap();
    let cmd_sub = a.declare_subscriber(keys.sim_cmd()).await.unwrap();
    let ping_pub = sayzen::bus::publisher(&a, "bench/ping".into())
        .await
        .unwrap();
    let pong_sub = a.declare_subscriber("bench/pong").await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;

    let mut stamper = Stamper::new("sim");
    let cmd_key = keys.sim_cmd();
    let (blocks, per_block, warmup) = if quick { (2, 200, 100) } else { (5, 1000, 300) };
    let mut bare = Vec::new();
    let mut full = Vec::new();
    for block in 0..=blocks {
        let n = if block == 0 { warmup } else { per_block };
        for _ in 0..n {
            let t = Instant::now();
            ping_pub.put(obs_bytes.clone()).await.unwrap();
            pong_sub.recv_async().await.unwrap();
            if block > 0 {
                bare.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        for _ in 0..n {
            let t = Instant::now();
            obs.tick += 1;
            obs.header = stamper.next(obs.tick, 0);
            obs_pub.put(encode(&obs)).await.unwrap();
            let sample = cmd_sub.recv_async().await.unwrap();
            let a = decode::<Action>(&cmd_key, &sample.payload().to_bytes()).unwrap();
            std::hint::black_box(a);
            if block > 0 {
                full.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
    bare.sort_by(f64::total_cmp);
    full.sort_by(f64::total_cmp);
    println!(
        "round trips: {} each, interleaved in {blocks} blocks after {warmup} warm-up; \
         sim/obs payload {} B, sim/cmd payload {} B",
        bare.len(),
        obs_bytes.len(),
        act_bytes.len()
    );
    println!("| path | p50 µs | p99 µs |");
    println!("|---|---|---|");
    let (b50, b99) = (percentile(&bare, 0.5), percentile(&bare, 0.99));
    let (f50, f99) = (percentile(&full, 0.5), percentile(&full, 0.99));
    println!("| bare zenoh ping-pong, same bytes | {b50:.0} | {b99:.0} |");
    println!("| sayzen sim/obs → sim/cmd (encode + decode both ways) | {f50:.0} | {f99:.0} |");
    println!("| ratio | {:.2} | {:.2} |", f50 / b50, f99 / b99);
    skill.abort();
    echo.abort();
    let _ = a.close().await;
    let _ = b.close().await;
}

async fn soak(seconds: u64) {
    let (publisher, rec_session, _) = pair().await;
    let keys = Keys::new("bot").unwrap();
    let dir = std::env::temp_dir().join(format!("sayzen-bench-bus-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("soak.mcap").display().to_string();
    let (stop_tx, stop_rx) = watch::channel(false);
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
    let cfg = RecorderActorConfig {
        path: path.clone(),
        topics: None,
        info: Default::default(),
    };
    let rec = tokio::spawn(recorder_actor::run(
        rec_session,
        keys.clone(),
        cfg,
        stop_rx,
        Some(ready_tx),
    ));
    ready_rx.await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;

    const CHANNELS: usize = 10;
    let mut pubs = Vec::new();
    for k in 0..CHANNELS {
        let key = format!("{}/bench/ch{k}", keys.prefix());
        pubs.push(sayzen::bus::publisher(&publisher, key).await.unwrap());
    }
    let mut stampers: Vec<Stamper> = (0..CHANNELS)
        .map(|k| Stamper::new(format!("bench{k}")))
        .collect();
    let ticks = seconds * 1000;
    let mut interval = tokio::time::interval(Duration::from_millis(1));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let start = Instant::now();
    let mut sent = 0u64;
    for tick in 0..ticks {
        interval.tick().await;
        for (k, p) in pubs.iter().enumerate() {
            let a = Action {
                header: stampers[k].next(tick, sayzen::bus::now_ns()),
                ..action(None, 0)
            };
            p.put(encode(&a)).await.unwrap();
            sent += 1;
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_secs(1)).await;
    stop_tx.send(true).unwrap();
    let status = rec.await.unwrap().unwrap();
    let bench: Vec<_> = status
        .channels
        .iter()
        .filter(|c| c.topic.contains("/bench/"))
        .collect();
    let recorded: u64 = bench.iter().map(|c| c.messages).sum();
    let gaps: u64 = bench.iter().map(|c| c.gaps).sum();
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    println!(
        "recorder soak: {CHANNELS} channels × 1 kHz for {seconds} s (took {elapsed:.1} s), Action messages of ~{} B",
        encode(&action(None, 0)).len()
    );
    println!("| published | recorded | sequence gaps | file MB |");
    println!("|---|---|---|---|");
    println!(
        "| {sent} | {recorded} | {gaps} | {:.1} |",
        size as f64 / 1e6
    );
    let _ = publisher.close().await;
    let _ = std::fs::remove_dir_all(&dir);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let seconds = args
        .iter()
        .position(|a| a == "--seconds")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(if quick { 3 } else { 30 });
    let rt = tokio::runtime::Runtime::new().expect("tokio runtime");
    rt.block_on(async {
        round_trips(quick).await;
        soak(seconds).await;
    });
}
