//! `sayzen replay --rate 0` measured in one process over tcp loopback, as a multiple of
//! the recording's real time, beside a bare loop that puts the same messages on the
//! same keys with no schedule (the baseline: what zenoh alone costs).
//!
//! The recording is made here by the real sim: 60 s at 10 Hz (600 ticks), each tick a
//! `sim/obs` with its 64×64 RGB-D image, a `sim/cmd`, and the three `viz/*` views, as
//! the sim actor publishes them, written by the real recorder.
//!
//! `cargo bench -p sayzen --bench replay [-- --ticks N] [-- --runs N]`

use std::time::{Duration, Instant};

use indicatif::ProgressBar;
use sayzen::net::{Role, ZenohArgs};
use sayzen::replayer::play;
use sayzen_recorder::replay::{Player, ReplayConfig};
use sayzen_recorder::{Recorder, RecorderConfig};
use sayzen_schemas::{encode, Action, Keys, SceneSpec, Stamper};
use sayzen_sim::{viz, Driver, SimConfig};
use zenoh::qos::CongestionControl;

fn arg(name: &str, default: u64) -> u64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn recording_bytes(ticks: u64) -> Vec<u8> {
    let keys = Keys::new("bot").unwrap();
    let scene = SceneSpec {
        objects: [
            "red block",
            "blue block",
            "yellow block",
            "green bowl",
            "red bowl",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        seed: 1,
        poses: None,
    };
    let mut d = Driver::new(SimConfig::default(), &scene).unwrap();
    let path =
        std::env::temp_dir().join(format!("sayzen-replay-bench-{}.mcap", std::process::id()));
    let mut rec = Recorder::create(path.to_str().unwrap(), RecorderConfig::default()).unwrap();
    let (mut obs_s, mut cmd_s) = (Stamper::new("sim"), Stamper::new("skills/pick"));
    let t0 = 1_800_000_000_000_000_000u64;
    for t in 0..ticks {
        let now = t0 + t * 100_000_000;
        let a = Action {
            header: cmd_s.next(t, now),
            dx: 0.01 * ((t % 20) as f64 - 10.0) / 10.0,
            dz: -0.005,
            ..Default::default()
        };
        rec.record(&keys.sim_cmd(), &encode(&a), now).unwrap();
        let applied = d.step(Some(&a));
        let (obs, frame) = d.observe(obs_s.next(t + 1, now), applied);
        rec.record(&keys.sim_obs(), &encode(&obs), now + 1).unwrap();
        let w = d.world();
        let views = [
            (
                keys.viz_scene(),
                serde_json::to_vec(&viz::scene_update(w, now)).unwrap(),
            ),
            (
                keys.viz_tf(),
                serde_json::to_vec(&viz::frame_transforms(w, now)).unwrap(),
            ),
            (
                keys.viz_camera(),
                serde_json::to_vec(&viz::raw_image(frame.as_ref().unwrap(), now)).unwrap(),
            ),
        ];
        for (k, v) in views {
            rec.record(&k, &v, now + 2).unwrap();
        }
    }
    rec.finish(t0 + ticks * 100_000_000).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    bytes
}

fn main() {
    let ticks = arg("--ticks", 600);
    let runs = arg("--runs", 3);
    let bytes = recording_bytes(ticks);
    let rec = sayzen_recorder::read("bench", &bytes).unwrap();
    let ordered = rec.by_log_time();
    let recorded_s = (ordered.last().unwrap().log_time - ordered[0].log_time) as f64 / 1e9;
    let payload: usize = ordered.iter().map(|m| m.data.len()).sum();
    println!(
        "recording: {} messages, {:.1} MB, {recorded_s:.1} s",
        ordered.len(),
        payload as f64 / 1e6
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let a = ZenohArgs::loopback(&[&ep], &[]).open(Role::Host).await.unwrap();
        let b = ZenohArgs::loopback(&["tcp/127.0.0.1:0"], &[&ep])
            .open(Role::Member)
            .await
            .unwrap();
        let sub = b
            .declare_subscriber("sayzen/bot/**")
            .with(zenoh::handlers::FifoChannel::new(1 << 16))
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(500)).await;
        let n = ordered.len();
        // The subscriber's queue holds a whole run, so publishing never waits on it;
        // a run ends when the last message has arrived.
        assert!(n < 1 << 16);
        let drain = || async {
            let mut got = 0;
            while got < n {
                match tokio::time::timeout(Duration::from_secs(10), sub.recv_async()).await {
                    Ok(Ok(_)) => got += 1,
                    _ => break,
                }
            }
            got
        };
        let mut bare = Vec::new();
        let mut replay = Vec::new();
        for _ in 0..runs {
            // Baseline: every message put on its key, no schedule.
            let t = Instant::now();
            for m in &ordered {
                a.put(m.channel.topic.as_str(), m.data.clone())
                    .congestion_control(CongestionControl::Block)
                    .await
                    .unwrap();
            }
            let got = drain().await;
            bare.push(t.elapsed().as_secs_f64());
            assert_eq!(got, n, "baseline lost messages");

            // The replay: Player at rate 0 and the replay loop of `sayzen replay`.
            let cfg = ReplayConfig { rate: 0.0, ..Default::default() };
            let mut player = Player::new(&ordered, &cfg).unwrap();
            let t = Instant::now();
            play(&a, &ordered, &mut player, None, "bench", &ProgressBar::hidden())
                .await
                .unwrap();
            let got = drain().await;
            replay.push(t.elapsed().as_secs_f64());
            assert_eq!(got, n, "replay lost messages");
        }
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (b_s, r_s) = (med(&mut bare), med(&mut replay));
        println!(
            "bare put loop: {b_s:.3} s = {:.0}× real time ({:.0} msg/s)",
            recorded_s / b_s,
            n as f64 / b_s
        );
        println!(
            "replay --rate 0: {r_s:.3} s = {:.0}× real time ({:.0} msg/s), {:.2}× the bare loop's time",
            recorded_s / r_s,
            n as f64 / r_s,
            r_s / b_s
        );
        let _ = a.close().await;
        let _ = b.close().await;
    });
}
