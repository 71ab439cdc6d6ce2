//! Recordings as users use them, across processes: `verify` proves a run and catches a
//! tampered one, `replay` republishes every message in order and obeys `replay/control`,
//! and `replay --viz` serves the recorded views to a Foxglove WebSocket client.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use sayzen::bus;
use sayzen::net::{Role, ZenohArgs};
use sayzen_schemas::{Header, Keys, Observation, ReplayCommand, ReplayControl, ReplayStatus};
use sayzen_tests::{free_port, repo_root, sayzen_bin, temp_dir, verify_json, Procs};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// One scripted pick-and-place, recorded once for every test of this file (on the wall
/// clock, so that the recording spans seconds to pause and seek in).
fn recording() -> &'static PathBuf {
    static REC: OnceLock<PathBuf> = OnceLock::new();
    REC.get_or_init(|| {
        let path = temp_dir("replay").join("demo.mcap");
        let out = Command::new(sayzen_bin())
            .args([
                "demo",
                "put the blue block in the green bowl",
                "--experts",
                "--speed",
                "5",
                "--record",
            ])
            .arg(&path)
            .args(["-l", &format!("tcp/127.0.0.1:{}", free_port())])
            .output()
            .expect("run sayzen demo");
        assert!(
            out.status.success(),
            "demo failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        path
    })
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("runtime")
}

#[test]
fn verify_finds_a_recording_identical_and_a_tampered_one_not() {
    let rec = recording();
    let (code, v) = verify_json(rec);
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["identical"], true);
    assert!(
        v["simulation"]["commands"].as_u64().unwrap_or(0) > 10,
        "{v}"
    );

    // Change one recorded command's delta and write the file again.
    let bytes = std::fs::read(rec).unwrap();
    let mut r = sayzen_recorder::read("demo", &bytes).unwrap();
    let cmd = r
        .messages
        .iter_mut()
        .filter(|m| m.channel.topic.ends_with("/sim/cmd"))
        .nth(5)
        .expect("a sixth command");
    let mut a: serde_json::Value = serde_json::from_slice(&cmd.data).unwrap();
    a["dx"] = serde_json::json!(a["dx"].as_f64().unwrap() + 0.003);
    cmd.data = serde_json::to_vec(&a).unwrap();
    let tampered = rec.with_file_name("tampered.mcap");
    sayzen_recorder::recover(&r, "demo", std::fs::File::create(&tampered).unwrap()).unwrap();
    let (code, v) = verify_json(&tampered);
    assert_eq!(code, Some(1), "{v}");
    assert_eq!(v["identical"], false);
    let d = &v["simulation"]["divergence"];
    assert!(d["tick"].as_u64().is_some(), "{v}");
    assert!(!d["field"].as_str().unwrap_or_default().is_empty(), "{v}");

    // A lost observation: verify cannot go past it, and replay warns about the loss.
    let mut r = sayzen_recorder::read("demo", &bytes).unwrap();
    let lost = r
        .messages
        .iter()
        .enumerate()
        .filter(|(_, m)| m.channel.topic.ends_with("/sim/obs"))
        .nth(10)
        .map(|(i, _)| i)
        .expect("an eleventh observation");
    r.messages.remove(lost);
    let gappy = rec.with_file_name("gappy.mcap");
    sayzen_recorder::recover(&r, "demo", std::fs::File::create(&gappy).unwrap()).unwrap();
    let (code, v) = verify_json(&gappy);
    assert_eq!(code, Some(1), "{v}");
    let err = v["simulation"]["error"].as_str().unwrap_or_default();
    assert!(err.contains("not in the recording"), "{v}");
    let out = Command::new(sayzen_bin())
        .arg("replay")
        .arg(&gappy)
        .args([
            "--rate",
            "0",
            "--json",
            "-l",
            &format!("tcp/127.0.0.1:{}", free_port()),
        ])
        .output()
        .expect("replay");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("1 messages on sayzen/bot/sim/obs were lost"),
        "{stderr}"
    );

    // Not a recording at all: bad input.
    let out = Command::new(sayzen_bin())
        .args(["verify"])
        .arg(repo_root().join("README.md"))
        .output()
        .expect("verify");
    assert_eq!(out.status.code(), Some(2));

    // Another robot's recording: bad usage, naming the robot to pass.
    let out = Command::new(sayzen_bin())
        .args(["verify", "--robot", "arm2"])
        .arg(rec)
        .output()
        .expect("verify");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("pass --robot bot"), "{stderr}");
}

#[test]
fn replay_republishes_every_message_in_log_order() {
    let rec = recording();
    let bytes = std::fs::read(rec).unwrap();
    let file = sayzen_recorder::read("demo", &bytes).unwrap();
    let ordered = file.by_log_time();
    let expect_ticks: Vec<u64> = ordered
        .iter()
        .filter(|m| m.channel.topic == "sayzen/bot/sim/obs")
        .map(|m| serde_json::from_slice::<Observation>(&m.data).unwrap().tick)
        .collect();
    rt().block_on(async {
        let port = free_port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let session = ZenohArgs::loopback(&[&ep], &[])
            .open(Role::Member)
            .await
            .unwrap();
        let sub = session
            .declare_subscriber("sayzen/bot/**")
            .with(zenoh::handlers::FifoChannel::new(1 << 16))
            .await
            .unwrap();
        let out = tokio::process::Command::new(sayzen_bin())
            .arg("replay")
            .arg(rec)
            .args(["--rate", "0", "--json", "-e", &ep, "-l", "tcp/127.0.0.1:0"])
            .output()
            .await
            .expect("replay");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["status"]["sent"], ordered.len() as u64);
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut got = Vec::new();
        while let Ok(Some(s)) = sub.try_recv() {
            got.push((
                s.key_expr().as_str().to_string(),
                s.payload().to_bytes().to_vec(),
            ));
        }
        assert_eq!(got.len(), ordered.len(), "every recorded message arrived");
        let ticks: Vec<u64> = got
            .iter()
            .filter(|(k, _)| k == "sayzen/bot/sim/obs")
            .map(|(_, d)| serde_json::from_slice::<Observation>(d).unwrap().tick)
            .collect();
        assert_eq!(ticks, expect_ticks, "observations in recorded order");
        assert!(
            got.iter().zip(&ordered).all(|(g, m)| g.1 == m.data),
            "bytes as recorded"
        );
        let _ = session.close().await;
    });
}

#[test]
fn replay_control_pauses_seeks_and_resumes() {
    let rec = recording();
    rt().block_on(async {
        let ep = format!("tcp/127.0.0.1:{}", free_port());
        let _child = Procs::one(
            "replay",
            Command::new(sayzen_bin())
                .arg("replay")
                .arg(rec)
                .args(["--rate", "1", "--loop", "--json", "-l", &ep])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("replay"),
        );
        let client = ZenohArgs::loopback(&[], &[&ep]);
        let session = {
            let t = Instant::now();
            loop {
                if let Ok(s) = client.open(Role::Client).await {
                    break s;
                }
                assert!(
                    t.elapsed() < Duration::from_secs(20),
                    "replay never listened"
                );
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        };
        let keys = Keys::new("bot").unwrap();
        let ask = |command| {
            let (session, key) = (session.clone(), keys.replay_control());
            async move {
                let req = ReplayControl {
                    header: Header::new("test"),
                    command,
                };
                bus::request::<_, ReplayStatus>(&session, &key, &req, Duration::from_secs(5)).await
            }
        };
        let t = Instant::now();
        let first = loop {
            if let Ok(s) = ask(ReplayCommand::Status).await {
                break s;
            }
            assert!(t.elapsed() < Duration::from_secs(20), "no replay/control");
            tokio::time::sleep(Duration::from_millis(200)).await;
        };
        assert!(!first.paused && first.total > 100, "{first:?}");
        let paused = ask(ReplayCommand::Pause).await.unwrap();
        assert!(paused.paused);
        tokio::time::sleep(Duration::from_millis(400)).await;
        let still = ask(ReplayCommand::Status).await.unwrap();
        assert_eq!(still.sent, paused.sent, "nothing sent while paused");
        assert_eq!(still.position_s, paused.position_s);
        let sought = ask(ReplayCommand::Seek { seconds: 1.0 }).await.unwrap();
        assert!((sought.position_s - 1.0).abs() < 1e-6, "{sought:?}");
        let resumed = ask(ReplayCommand::Resume).await.unwrap();
        assert!(!resumed.paused);
        tokio::time::sleep(Duration::from_millis(400)).await;
        let moving = ask(ReplayCommand::Status).await.unwrap();
        assert!(moving.sent > resumed.sent, "{moving:?}");
        // A bad request is refused and the replay goes on.
        let bad = bus::request_raw::<ReplayStatus>(
            &session,
            &keys.replay_control(),
            br#"{"command":"#.to_vec(),
            Duration::from_secs(5),
        )
        .await;
        assert!(bad.is_err());
        let seek_bad = ask(ReplayCommand::Seek { seconds: -3.0 }).await;
        assert!(seek_bad.is_err());
        assert!(ask(ReplayCommand::Status).await.is_ok());
        let _ = session.close().await;
    });
}

#[test]
fn replay_viz_serves_foxglove_websocket() {
    let rec = recording();
    rt().block_on(async {
        let ws_port = free_port();
        let _child = Procs::one(
            "replay",
            Command::new(sayzen_bin())
                .arg("replay")
                .arg(rec)
                .args(["--rate", "1", "--loop", "--topics", "viz/*", "--viz"])
                .arg(format!("127.0.0.1:{ws_port}"))
                .args(["-l", &format!("tcp/127.0.0.1:{}", free_port())])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("replay"),
        );
        let mut req = format!("ws://127.0.0.1:{ws_port}").into_client_request().unwrap();
        req.headers_mut()
            .insert("sec-websocket-protocol", "foxglove.websocket.v1".parse().unwrap());
        let t = Instant::now();
        let (mut ws, resp) = loop {
            match tokio_tungstenite::connect_async(req.clone()).await {
                Ok(c) => break c,
                Err(_) if t.elapsed() < Duration::from_secs(20) => {
                    tokio::time::sleep(Duration::from_millis(200)).await
                }
                Err(e) => panic!("no Foxglove server: {e}"),
            }
        };
        assert_eq!(resp.headers()["sec-websocket-protocol"], "foxglove.websocket.v1");
        let foxglove_scene: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(repo_root().join("schemas/foxglove/foxglove.SceneUpdate.json"))
                .unwrap_or_else(|e| panic!("{}: {e}", repo_root().display())),
        )
        .unwrap();
        let mut server_info = false;
        let mut scene_channel = None;
        let mut frame = None;
        let deadline = Instant::now() + Duration::from_secs(30);
        while frame.is_none() {
            let msg = tokio::time::timeout_at(deadline.into(), ws.next())
                .await
                .expect("a Foxglove message in time")
                .expect("open")
                .expect("readable");
            match msg {
                Message::Text(t) => {
                    let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                    match v["op"].as_str() {
                        Some("serverInfo") => server_info = true,
                        Some("advertise") => {
                            for c in v["channels"].as_array().unwrap() {
                                if c["topic"] == "sayzen/bot/viz/scene" {
                                    assert_eq!(c["schemaName"], "foxglove.SceneUpdate");
                                    assert_eq!(c["schemaEncoding"], "jsonschema");
                                    let schema: serde_json::Value =
                                        serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
                                    assert_eq!(schema, foxglove_scene, "Foxglove's own schema");
                                    let id = c["id"].as_u64().unwrap();
                                    scene_channel = Some(id);
                                    ws.send(Message::text(
                                        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": id}]}).to_string(),
                                    ))
                                    .await
                                    .unwrap();
                                }
                            }
                        }
                        _ => {}
                    }
                }
                Message::Binary(b) => {
                    let (sub, _, payload) =
                        sayzen_recorder::foxglove::parse_message_data(&b).expect("a message frame");
                    assert_eq!(sub, 9);
                    frame = Some(serde_json::from_slice::<serde_json::Value>(payload).unwrap());
                }
                _ => {}
            }
        }
        assert!(server_info && scene_channel.is_some());
        let scene = frame.unwrap();
        assert!(scene["entities"].as_array().is_some_and(|e| !e.is_empty()), "{scene}");
    });
}
