//! `sayzen run` as a user runs it: the language model plans, the learned skills act,
//! over zenoh in one process; every step was chosen by the score table it reports.

use std::process::{Command, Stdio};
use std::time::Duration;

use sayzen_tests::{free_port, sayzen_bin, temp_dir};

#[test]
fn run_plans_and_carries_out_a_pick_and_place() {
    let dir = temp_dir("run");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    // Real time, so that a second process has the time to look at the running plan.
    let child = Command::new(sayzen_bin())
        .args([
            "run",
            "put the blue block in the green bowl",
            "--success",
            "in(blue block, green bowl)",
            "--speed",
            "1",
            "--json",
            "--record",
        ])
        .arg(dir.join("run.mcap"))
        .args(["-l", &endpoint])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sayzen run");
    // `sayzen status --json` in a second process, as a client of the first, until it
    // lists the plan (bounded: about a minute).
    let mut seen: Option<serde_json::Value> = None;
    for _ in 0..120 {
        std::thread::sleep(Duration::from_millis(500));
        let st = Command::new(sayzen_bin())
            .args(["status", "--json", "-e", &endpoint])
            .output()
            .expect("run sayzen status");
        if !st.status.success() {
            continue;
        }
        let v: serde_json::Value =
            serde_json::from_slice(&st.stdout).expect("status prints one JSON document");
        if let Some(p) = v["plans"].as_array().and_then(|p| p.first()) {
            seen = Some(p.clone());
            break;
        }
    }
    let out = child.wait_with_output().expect("wait for sayzen run");
    let seen = seen.expect("sayzen status listed the running plan");
    assert_eq!(seen["instruction"], "put the blue block in the green bowl");
    let state = seen["state"]["state"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(
        ["accepted", "planning", "executing", "succeeded"].contains(&state.as_str()),
        "{seen}"
    );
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
    // A failed step may be retried (the skills act against the sim's real-time clock);
    // the steps that succeeded, then "done", are the plan.
    let texts: Vec<&str> = steps
        .iter()
        .filter(|s| s["outcome"] == "succeeded" || s["text"] == "done")
        .filter_map(|s| s["text"].as_str())
        .collect();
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
    // The recording holds the planner's events, score tables included.
    let inspect = Command::new(sayzen_bin())
        .args(["inspect", "--json"])
        .arg(dir.join("run.mcap"))
        .output()
        .expect("run sayzen inspect");
    let info: serde_json::Value = serde_json::from_slice(&inspect.stdout).expect("inspect JSON");
    let text = info.to_string();
    assert!(text.contains("planner/events"), "{text}");
    let plan_id = report["plan"]["plan_id"].as_str().expect("plan id");
    assert_eq!(seen["plan_id"], plan_id);

    // The run proves itself: re-simulated bit for bit, its score tables recomputed with
    // the same model.
    let verify = Command::new(sayzen_bin())
        .args(["verify", "--json"])
        .arg(dir.join("run.mcap"))
        .output()
        .expect("run sayzen verify");
    let v: serde_json::Value = serde_json::from_slice(&verify.stdout).expect("verify JSON");
    assert!(verify.status.success(), "{v}");
    assert_eq!(v["identical"], true, "{v}");
    assert!(
        v["simulation"]["observations"].as_u64().unwrap_or(0) > 10,
        "{v}"
    );
    let plans = v["plans"].as_array().expect("plans");
    assert_eq!(plans.len(), 1, "{v}");
    assert_eq!(plans[0]["plan_id"], plan_id);
    assert!(plans[0]["steps"].as_u64().unwrap_or(0) >= 3, "{v}");
}
