//! Recorder round trips: channels with schemas, gap counts, flushes that survive truncation.

use sayzen_schemas::{encode, Action, Header};

use crate::{inspect, read, recover, Recorder, RecorderConfig, RECOVERY_METADATA, STATS_METADATA};

fn action(seq: u64) -> Vec<u8> {
    let mut a = Action {
        header: Header::new("sim"),
        dx: 0.01,
        ..Default::default()
    };
    a.header.seq = seq;
    a.header.stamp_ns = 1_000 + seq;
    encode(&a)
}

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("sayzen-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn records_channels_schemas_and_gaps() {
    let path = temp("gaps.mcap");
    let mut rec = Recorder::create(path.to_str().unwrap(), RecorderConfig::default()).unwrap();
    for (i, seq) in [0u64, 1, 2, 4, 5, 9].iter().enumerate() {
        rec.record("sayzen/bot/sim/cmd", &action(*seq), 10 + i as u64)
            .unwrap();
    }
    rec.record(
        "sayzen/bot/viz/log",
        br#"{"timestamp":{"sec":0,"nsec":0}}"#,
        20,
    )
    .unwrap();
    rec.record("sayzen/bot/sim/obs", b"not json", 21).unwrap();
    let status = rec.status();
    assert_eq!(status.malformed, 1);
    assert_eq!(
        status
            .channels
            .iter()
            .find(|c| c.topic.ends_with("sim/cmd"))
            .unwrap()
            .gaps,
        4
    );
    rec.finish(30).unwrap();

    let bytes = std::fs::read(&path).unwrap();
    let ins = inspect("gaps", &bytes).unwrap();
    assert!(!ins.truncated, "{:?}", ins.error);
    let cmd = ins
        .channels
        .iter()
        .find(|c| c.topic == "sayzen/bot/sim/cmd")
        .unwrap();
    assert_eq!(
        (cmd.messages, cmd.gaps, cmd.schema.as_str()),
        (6, 4, "sayzen.Action")
    );
    assert_eq!(cmd.schema_encoding, "jsonschema");
    let log = ins
        .channels
        .iter()
        .find(|c| c.topic == "sayzen/bot/viz/log")
        .unwrap();
    assert_eq!(log.schema, "foxglove.Log");
    assert!(ins
        .channels
        .iter()
        .any(|c| c.schema == "sayzen.RecorderStatus"));
    assert!(ins.channels.iter().all(|c| !c.schema.is_empty()));
    assert_eq!(ins.metadata[STATS_METADATA]["total_gaps"], "4");
    assert!(inspect("x", b"not an mcap file").is_err());
}

#[test]
fn a_recording_names_the_robots_its_topics_are_under() {
    let path = temp("robots.mcap");
    let mut rec = Recorder::create(path.to_str().unwrap(), RecorderConfig::default()).unwrap();
    rec.record("sayzen/evalbot/sim/cmd", &action(0), 10)
        .unwrap();
    rec.record("sayzen/arm2/sim/cmd", &action(0), 11).unwrap();
    rec.record("sayzen/evalbot/sim/cmd", &action(1), 12)
        .unwrap();
    rec.record("elsewhere/x", &action(2), 13).unwrap();
    rec.finish(30).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let r = read(path.to_str().unwrap(), &bytes).unwrap();
    // And the recorder's own stats, under its robot (`bot` by default).
    assert_eq!(r.robots(), ["arm2", "bot", "evalbot"]);
}

#[test]
fn a_file_cut_after_a_flush_keeps_every_flushed_message() {
    let path = temp("cut.mcap");
    let cfg = RecorderConfig {
        flush_interval_ns: 100,
        ..Default::default()
    };
    let mut rec = Recorder::create(path.to_str().unwrap(), cfg).unwrap();
    for seq in 0..50u64 {
        rec.record("sayzen/bot/sim/cmd", &action(seq), seq * 10)
            .unwrap();
    }
    // 50 messages at 10 ns apart with a 100 ns interval: flushed through message 49's
    // predecessor boundary. Leak the writer without finishing, as a killed process would.
    std::mem::forget(rec);
    let bytes = std::fs::read(&path).unwrap();
    let ins = inspect("cut", &bytes).unwrap();
    assert!(ins.truncated);
    assert!(ins.messages >= 40, "only {} recovered", ins.messages);
    // Any prefix of the file reads without panicking.
    for cut in (0..bytes.len()).step_by(97) {
        let _ = inspect("cut", &bytes[..cut]);
        if let Ok(r) = read("cut", &bytes[..cut]) {
            let mut out = std::io::Cursor::new(Vec::new());
            recover(&r, "cut", &mut out).unwrap();
        }
    }

    // Recovery writes a complete file with every readable message, schema and metadata.
    let rec = read("cut", &bytes).unwrap();
    assert!(rec.truncated && rec.error.is_some());
    assert_eq!(rec.messages.len() as u64, ins.messages);
    let mut out = std::io::Cursor::new(Vec::new());
    let done = recover(&rec, "cut", &mut out).unwrap();
    assert_eq!(done.messages, ins.messages);
    let fixed = out.into_inner();
    let again = inspect("fixed", &fixed).unwrap();
    assert!(!again.truncated, "{:?}", again.error);
    assert_eq!(again.messages, ins.messages);
    assert!(again.metadata.contains_key(RECOVERY_METADATA));
    assert!(again
        .channels
        .iter()
        .any(|c| c.topic == "sayzen/bot/sim/cmd" && c.schema == "sayzen.Action"));
    assert!(again.channels.iter().all(|c| !c.schema.is_empty()));
    let back = read("fixed", &fixed).unwrap();
    assert_eq!(
        back.messages.iter().map(|m| &m.data).collect::<Vec<_>>(),
        rec.messages.iter().map(|m| &m.data).collect::<Vec<_>>()
    );
    assert!(
        mcap::Summary::read(&fixed).unwrap().is_some(),
        "not indexed"
    );
}
