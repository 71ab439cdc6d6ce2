//! `sayzen run` as a user runs it: the language model plans, the learned skills act,
//! over zenoh in one process; every step was chosen by the score table it reports.

use std::process::Command;

use sayzen_tests::{free_port, sayzen_bin, temp_dir};

#[test]
fn run_plans_and_carries_out_a_pick_and_place() {
    let dir = temp_dir("run");
    let out = Command::new(sayzen_bin())
        .args([
            "run",
            "put the blue block in the green bowl",
            "--speed",
            "5",
            "--json",
            "--record",
        ])
        .arg(dir.join("run.mcap"))
        .args(["-l", &format!("tcp/127.0.0.1:{}", free_port())])
        .output()
        .expect("run sayzen run");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {stdout}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(&stdout).expect("one JSON document");
    assert_eq!(report["plan"]["state"]["state"], "succeeded");
    let steps = report["plan"]["steps"].as_array().expect("steps");
    let texts: Vec<&str> = steps.iter().filter_map(|s| s["text"].as_str()).collect();
    assert_eq!(
        texts,
        [
            "pick up the blue block",
            "place it in the green bowl",
            "done"
        ]
    );
    for s in steps {
        // The chosen text is the best of its own table.
        let table = s["candidates"].as_array().expect("score table");
        let best = table
            .iter()
            .max_by(|a, b| {
                let (x, y) = (a["score"].as_f64(), b["score"].as_f64());
                x.unwrap_or(0.0).total_cmp(&y.unwrap_or(0.0))
            })
            .expect("candidates");
        assert_eq!(best["text"], s["text"]);
        assert!(table.len() > 5, "every template filled: {}", table.len());
    }
    assert!(dir.join("run.mcap").exists());
}
