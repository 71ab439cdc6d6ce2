//! `sayzen demo` as a user runs it: a real process, zenoh on loopback, a recording that an
//! independent reader (the `mcap` package from PyPI) opens with a schema on every channel.

use std::process::Command;

use sayzen_tests::{free_port, repo_root, sayzen_bin, temp_dir, verify_json};

#[test]
fn demo_puts_the_block_in_the_bowl_and_records_it() {
    let dir = temp_dir("demo");
    let mcap = dir.join("demo.mcap");
    let out = Command::new(sayzen_bin())
        .args([
            "demo",
            "put the blue block in the green bowl",
            "--json",
            "--record",
        ])
        .arg(&mcap)
        .args(["-l", &format!("tcp/127.0.0.1:{}", free_port())])
        .output()
        .expect("run sayzen demo");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {stdout}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&stdout).expect("one JSON document on stdout");
    assert_eq!(report["success"], true);
    assert_eq!(report["steps"].as_array().map(|s| s.len()), Some(2));

    // Our own reader.
    let bytes = std::fs::read(&mcap).unwrap();
    let ins = sayzen_recorder::inspect("demo", &bytes).unwrap();
    assert!(!ins.truncated);
    for key in [
        "sim/obs",
        "sim/cmd",
        "sim/episode",
        "viz/scene",
        "viz/tf",
        "viz/camera",
        "recorder/stats",
    ] {
        assert!(
            ins.channels
                .iter()
                .any(|c| c.topic == format!("sayzen/bot/{key}") && c.messages > 0),
            "no {key}"
        );
    }
    assert_eq!(ins.gaps, 0);

    // The demo ran in lockstep: every tick driven by a command, and re-simulated exactly.
    let (_, v) = verify_json(&mcap);
    assert_eq!(v["identical"], true, "{v}");
    assert_eq!(
        v["simulation"]["lockstep"], v["simulation"]["episodes"],
        "{v}"
    );
    let sim = &v["simulation"];
    assert!(sim["commands"].as_u64() > Some(10), "{v}");
    assert_eq!(sim["commands"], sim["observations"], "{v}");

    // An independent reader, which also validates the payloads against their schemas.
    let check = Command::new("python3")
        .arg(repo_root().join("scripts/check_mcap.py"))
        .arg(&mcap)
        .output()
        .expect("python3");
    assert!(
        check.status.success(),
        "check_mcap.py: {}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
}

#[test]
fn bad_usage_exits_2_and_writes_nothing() {
    let dir = temp_dir("usage");
    for args in [
        vec!["demo", "make me a cup of coffee"],
        vec!["demo", "put the teal block in the green bowl"],
        vec!["demo", ""],
        vec!["run", ""],
        vec!["run", "pick it up", "--scene", "{not json"],
        vec!["inspect", "/nonexistent/file.mcap"],
        vec!["experts", "--episodes", "0"],
        vec!["--robot", "a/b", "actors"],
        vec!["train", "--skill", "juggle"],
        vec!["train", "--variant", "lstm"],
        vec!["train", "--steps", "0"],
        vec!["models", "fetch", "gpt-9"],
    ] {
        let out = Command::new(sayzen_bin())
            .args(&args)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(
        !dir.join("runs").exists(),
        "a refused command wrote a recording"
    );
    assert!(
        !dir.join("models").exists(),
        "a refused train wrote model files"
    );
    // A file that is not MCAP is bad input too.
    std::fs::write(dir.join("x.mcap"), b"hello").unwrap();
    let out = Command::new(sayzen_bin())
        .args(["inspect", "x.mcap"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}
