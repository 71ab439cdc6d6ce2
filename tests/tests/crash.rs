//! Crash safety with a real recorder process: killed with SIGKILL at random moments
//! while messages stream in, it leaves a file that `inspect` calls truncated and from
//! which `recover` gets back every message older than the flush interval (1 s).
//!
//! `SAYZEN_KILL_TRIALS` sets the number of kills (CI: 3; the figure in
//! docs/BENCHMARKS.md: 20).

use std::collections::BTreeSet;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sayzen::bus;
use sayzen::net::{Role, ZenohArgs};
use sayzen_schemas::{encode, Action, Header, Keys, RecorderStatus};
use sayzen_tests::{free_port, sayzen_bin, temp_dir};

/// The recorder's default flush interval.
const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

#[test]
fn a_killed_recorder_loses_nothing_older_than_the_flush_interval() {
    let trials: u64 = std::env::var("SAYZEN_KILL_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let dir = temp_dir("crash");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let mut rng = 2026u64;
    let (mut old_total, mut old_recovered) = (0u64, 0u64);
    for trial in 0..trials {
        let run_for =
            Duration::from_millis(1500 + sayzen_schemas::fuzz::splitmix64(&mut rng) % 2500);
        let (old, recovered, sent, newest_lost) = rt.block_on(one_kill(&dir, trial, run_for));
        eprintln!(
            "trial {trial}: killed after {:.2} s of traffic; {sent} sent, {old} older than the flush interval, {recovered} of them recovered; newest loss {newest_lost:?}",
            run_for.as_secs_f64()
        );
        old_total += old;
        old_recovered += recovered;
    }
    eprintln!(
        "{trials} kills: {old_recovered} of {old_total} messages older than the flush interval recovered ({:.2}%)",
        100.0 * old_recovered as f64 / old_total.max(1) as f64
    );
    assert!(old_total > 0);
    assert_eq!(
        old_recovered, old_total,
        "a message older than the flush interval was lost"
    );
}

/// One trial: (messages older than the flush interval at the kill, how many of them
/// were recovered, messages sent, age of the newest lost message).
async fn one_kill(
    dir: &std::path::Path,
    trial: u64,
    run_for: Duration,
) -> (u64, u64, u64, Option<Duration>) {
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let keys = Keys::new("bot").unwrap();
    let session = ZenohArgs::loopback(&[&ep], &[])
        .open(Role::Member)
        .await
        .unwrap();
    let path = dir.join(format!("killed-{trial}.mcap"));
    let mut child = Command::new(sayzen_bin())
        .args(["recorder", "--out"])
        .arg(&path)
        .args(["-e", &ep, "-l", "tcp/127.0.0.1:0"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sayzen recorder");
    // Until the recorder answers, it may not have subscribed yet.
    let t = Instant::now();
    while bus::get::<RecorderStatus>(
        &session,
        &keys.recorder_status(),
        Duration::from_millis(500),
    )
    .await
    .is_err()
    {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the recorder never answered"
        );
    }
    let publisher = bus::publisher(&session, keys.sim_cmd()).await.unwrap();
    let mut sent_at: Vec<Instant> = Vec::new();
    let start = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(2));
    while start.elapsed() < run_for {
        tick.tick().await;
        let seq = sent_at.len() as u64;
        let a = Action {
            header: Header {
                seq,
                ..Header::new("crash-test")
            },
            dx: seq as f64 * 1e-6,
            ..Default::default()
        };
        publisher.put(encode(&a)).await.unwrap();
        sent_at.push(Instant::now());
    }
    child.kill().expect("SIGKILL the recorder");
    let killed_at = Instant::now();
    let _ = child.wait();
    let _ = session.close().await;

    let inspect = Command::new(sayzen_bin())
        .args(["inspect", "--json"])
        .arg(&path)
        .output()
        .unwrap();
    let ins: serde_json::Value = serde_json::from_slice(&inspect.stdout).expect("inspect JSON");
    assert_eq!(
        ins["truncated"], true,
        "a killed recorder's file is truncated"
    );
    let fixed = dir.join(format!("recovered-{trial}.mcap"));
    let out = Command::new(sayzen_bin())
        .arg("recover")
        .arg(&path)
        .arg(&fixed)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&fixed).unwrap();
    let rec = sayzen_recorder::read("recovered", &bytes).unwrap();
    assert!(
        !rec.truncated && rec.error.is_none(),
        "recover wrote a clean file"
    );
    let got: BTreeSet<u64> = rec
        .messages
        .iter()
        .filter(|m| m.channel.topic == keys.sim_cmd())
        .filter_map(|m| sayzen_recorder::probe(&m.data).map(|h| h.seq))
        .collect();
    let old: Vec<u64> = (0..sent_at.len() as u64)
        .filter(|&s| killed_at.duration_since(sent_at[s as usize]) > FLUSH_INTERVAL)
        .collect();
    let recovered = old.iter().filter(|s| got.contains(s)).count() as u64;
    let newest_lost = (0..sent_at.len() as u64)
        .filter(|s| !got.contains(s))
        .map(|s| killed_at.duration_since(sent_at[s as usize]))
        .max();
    (
        old.len() as u64,
        recovered,
        sent_at.len() as u64,
        newest_lost,
    )
}
