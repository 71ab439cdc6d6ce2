//! `sayzen eval --workers N`: a suite spread over two sim + skills stacks in four other
//! processes, found over zenoh by their robot names, gives the same results as the same
//! suite on one of them.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sayzen_tests::{free_port, sayzen_bin, temp_dir, Procs};

const SUITE: &str = r#"{"id": "w-1", "category": "seen", "instruction": "put the red block in the green bowl", "scene": {"objects": ["red block", "blue block", "green bowl"], "seed": 5}, "success": ["in(red block, green bowl)"]}
{"id": "w-2", "category": "seen", "instruction": "pick up the blue block", "scene": {"objects": ["blue block", "yellow block", "red bowl"], "seed": 6}, "success": ["held(blue block)"]}
{"id": "w-3", "category": "seen", "instruction": "put the yellow block in the red bowl", "scene": {"objects": ["yellow block", "green block", "red bowl", "blue bowl"], "seed": 7}, "success": ["in(yellow block, red bowl)"]}
{"id": "w-4", "category": "infeasible", "instruction": "bake a cake", "scene": {"objects": ["red block", "green bowl"], "seed": 8}, "success": [], "expect": "refuse"}
"#;

fn eval(dir: &std::path::Path, ep: &str, workers: usize) -> serde_json::Value {
    let out = Command::new(sayzen_bin())
        .args(["eval", "--suite"])
        .arg(dir.join("suite.jsonl"))
        .args(["--workers", &workers.to_string(), "--json", "-e", ep])
        .output()
        .expect("eval");
    assert!(
        out.status.success(),
        "eval --workers {workers}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("eval JSON")
}

#[test]
fn eval_on_two_stacks_matches_eval_on_one() {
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
        let mut sim = vec!["sim", "--speed", "5", "--robot", robot, "-l", &listen];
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
    let pick = |v: &serde_json::Value| -> Vec<(String, serde_json::Value, bool, bool)> {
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
                )
            })
            .collect()
    };
    assert_eq!(pick(&parallel), pick(&one), "two stacks and one disagree");
    assert_eq!(pick(&one).len(), 4);
    assert_eq!(
        parallel["overall"]["planning_success"],
        one["overall"]["planning_success"]
    );
}
