//! Lockstep makes an evaluation independent of how it is spread: the same suite run
//! serially in one process (twice), and with `sayzen eval --workers N` over two sim +
//! skills stacks in four other processes (found over zenoh by their robot names), ends
//! every episode in the same state, to the hash of the physics.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sayzen_tests::{free_port, sayzen_bin, temp_dir, Procs};

const SUITE: &str = r#"{"id": "w-1", "category": "seen", "instruction": "put the red block in the green bowl", "scene": {"objects": ["red block", "blue block", "green bowl"], "seed": 5}, "success": ["in(red block, green bowl)"]}
{"id": "w-2", "category": "seen", "instruction": "pick up the blue block", "scene": {"objects": ["blue block", "yellow block", "red bowl"], "seed": 6}, "success": ["held(blue block)"]}
{"id": "w-3", "category": "seen", "instruction": "put the yellow block in the red bowl", "scene": {"objects": ["yellow block", "green block", "red bowl", "blue bowl"], "seed": 7}, "success": ["in(yellow block, red bowl)"]}
{"id": "w-4", "category": "infeasible", "instruction": "bake a cake", "scene": {"objects": ["red block", "green bowl"], "seed": 8}, "success": [], "expect": "refuse"}
"#;

/// `sayzen eval --json` of the suite: over `workers` stacks found at `ep`, or (0) on its
/// own stack of scripted skills in this process, listening on a port of its own.
fn eval(dir: &std::path::Path, ep: &str, workers: usize) -> serde_json::Value {
    let mut cmd = Command::new(sayzen_bin());
    cmd.args(["eval", "--suite"])
        .arg(dir.join("suite.jsonl"))
        .arg("--json");
    if workers == 0 {
        let own = format!("tcp/127.0.0.1:{}", free_port());
        cmd.args(["--experts", "-l", &own]);
    } else {
        cmd.args(["--workers", &workers.to_string(), "-e", ep]);
    }
    let out = cmd.output().expect("eval");
    assert!(
        out.status.success(),
        "eval --workers {workers}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("eval JSON")
}

#[test]
fn lockstep_evals_agree_serially_and_over_workers() {
    let dir = temp_dir("workers");
    std::fs::write(dir.join("suite.jsonl"), SUITE).unwrap();
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let mut procs = Procs::default();
    for robot in ["w1", "w2"] {
        let listen = if robot == "w1" {
            ep.clone()
        } else {
            "tcp/127.0.0.1:0".into()
        };
        let mut sim = vec!["sim", "--robot", robot, "-l", &listen];
        if robot != "w1" {
            sim.extend(["-e", &ep]);
        }
        for args in [
            sim,
            vec!["skills", "--experts", "--robot", robot, "-e", &ep],
        ] {
            let child = Command::new(sayzen_bin())
                .args(&args)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            procs.adopt(args[0], child);
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    // Until both stacks are found (bounded).
    let t = Instant::now();
    let parallel = loop {
        let out = Command::new(sayzen_bin())
            .args(["eval", "--suite"])
            .arg(dir.join("suite.jsonl"))
            .args(["--workers", "2", "--json", "-e", &ep])
            .output()
            .unwrap();
        if out.status.success() {
            break serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap();
        }
        assert!(
            out.status.code() == Some(2) && t.elapsed() < Duration::from_secs(60),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::thread::sleep(Duration::from_secs(1));
    };
    let one = eval(&dir, &ep, 1);
    let serial = [eval(&dir, &ep, 0), eval(&dir, &ep, 0)];
    type Row = (String, serde_json::Value, bool, bool, u64, String);
    let pick = |v: &serde_json::Value| -> Vec<Row> {
        v["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| {
                (
                    e["id"].as_str().unwrap().to_string(),
                    e["planned"].clone(),
                    e["planning_success"].as_bool().unwrap(),
                    e["execution_success"].as_bool().unwrap(),
                    e["tick"].as_u64().unwrap(),
                    e["state_hash"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    };
    assert_eq!(
        pick(&serial[0]),
        pick(&serial[1]),
        "two serial runs disagree"
    );
    assert_eq!(
        pick(&parallel),
        pick(&serial[0]),
        "two stacks and serial disagree"
    );
    assert_eq!(
        pick(&one),
        pick(&serial[0]),
        "one stack and serial disagree"
    );
    assert_eq!(pick(&one).len(), 4);
    // The episodes ran (the sim advanced) and every hash is a hash.
    assert!(pick(&one)
        .iter()
        .take(3)
        .all(|r| r.4 > 0 && r.5.len() >= 16));
    assert!(pick(&one).iter().take(3).all(|r| r.3), "{one}");
    assert_eq!(
        parallel["overall"]["planning_success"],
        one["overall"]["planning_success"]
    );
}
