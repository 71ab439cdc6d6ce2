//! Asking for help across processes, with the real planner (the shipped adapter and its
//! calibration): an ambiguous instruction makes the plan wait in `asking` with its
//! question and options; `sayzen instruct --answer PLAN N` from another process answers
//! it (a wrong option or a plan that is not asking is bad input, exit 2, and changes
//! nothing), and the plan goes on with the chosen step. `sayzen run` with no terminal
//! refuses with the question in its reason.

use std::process::Command;
use std::time::Duration;

use sayzen::bus::{self, Subscriber};
use sayzen_schemas::{decode, ActorStatus, Keys, PlanEvent, PlanEventKind, PlanState, PlanStatus};
use sayzen_tests::{alive, free_port, hub, instruct, sayzen_bin, temp_dir, wait_for, Procs};

/// Which block is meant is left open (two on the table); the shipped planner asks.
const SENTENCE: &str = "put that block in the orange bowl";

async fn next_event(events: &Subscriber, plan: &str, secs: u64) -> PlanEvent {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let s = tokio::time::timeout_at(deadline, events.recv_async())
            .await
            .unwrap_or_else(|_| panic!("no event of plan {plan} within {secs} s"))
            .expect("events");
        let ev: PlanEvent = decode(s.key_expr().as_str(), &s.payload().to_bytes()).expect("event");
        if ev.plan_id == plan {
            return ev;
        }
    }
}

fn answer(ep: &str, plan: &str, n: &str) -> std::process::Output {
    Command::new(sayzen_bin())
        .args(["instruct", "--answer", plan, n, "-e", ep])
        .output()
        .expect("run sayzen instruct --answer")
}

#[test]
fn an_ambiguous_instruction_waits_for_an_answer_from_another_process() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let dir = temp_dir("ask");
        let ep = format!("tcp/127.0.0.1:{}", free_port());
        let keys = Keys::new("bot").unwrap();
        let hub = hub(&ep).await;
        let events = bus::subscriber(&hub, keys.planner_events()).await.unwrap();
        let mut procs = Procs::default();
        let e = ["-e", ep.as_str(), "-l", "tcp/127.0.0.1:0"];
        for (name, args) in [
            ("sim", vec!["sim", "--speed", "1"]),
            ("skills", vec!["skills", "--experts"]),
            ("planner", vec!["planner", "--state", "none"]),
        ] {
            let all: Vec<&str> = args.into_iter().chain(e).collect();
            procs.spawn(name, &all, &dir);
        }
        wait_for("planner", 90, async || {
            bus::get::<ActorStatus>(&hub, &keys.actor_status("planner"), Duration::from_secs(1))
                .await
                .ok()
        })
        .await;
        wait_for("sim", 30, async || {
            (!alive(&hub, &keys, "sim").await.is_empty()).then_some(())
        })
        .await;
        let scene = sayzen_schemas::SceneSpec {
            objects: ["green block", "gray block", "orange bowl"]
                .map(String::from)
                .to_vec(),
            seed: 7,
            poses: None,
        };
        let spec = sayzen_schemas::EpisodeSpec::request(sayzen_schemas::Header::new("test"), scene);
        let _: sayzen_schemas::WorldState =
            bus::request(&hub, &keys.sim_reset(), &spec, Duration::from_secs(5))
                .await
                .expect("reset");
        let plan = instruct(&hub, &keys, SENTENCE, &[]).await;
        let options = loop {
            match next_event(&events, &plan, 120).await.kind {
                PlanEventKind::Question { options, .. } => break options,
                PlanEventKind::PlanDone { state } => {
                    panic!("the plan ended without asking: {state}")
                }
                _ => {}
            }
        };
        assert!(
            options.iter().all(|o| o.starts_with("pick up the")),
            "{options:?}"
        );
        let status: PlanStatus = bus::get(&hub, &keys.planner_plan(&plan), Duration::from_secs(5))
            .await
            .expect("status");
        assert!(matches!(&status.state, PlanState::Asking { options: o, .. } if *o == options));
        // Bad answers: exit 2, nothing changes.
        let out = answer(&ep, &plan, &(options.len() + 1).to_string());
        assert_eq!(
            out.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let out = answer(&ep, "nosuchplan", "1");
        assert_eq!(
            out.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // The last option (the model's likeliest is the first).
        let k = options.len();
        let out = answer(&ep, &plan, &k.to_string());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut started = Vec::new();
        let end = loop {
            match next_event(&events, &plan, 120).await.kind {
                PlanEventKind::StepChosen { step, .. } => started.push(step.text),
                PlanEventKind::PlanDone { state } => break state,
                _ => {}
            }
        };
        assert_eq!(end, PlanState::Succeeded, "{started:?}");
        assert_eq!(started.first(), options.last(), "{started:?}");
        // The plan has ended: answering it again is bad input.
        let out = answer(&ep, &plan, "1");
        assert_eq!(
            out.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        drop(procs);
    });
}

#[test]
fn sayzen_run_with_no_terminal_refuses_with_the_question() {
    let port = free_port();
    let out = Command::new(sayzen_bin())
        .args([
            "run",
            SENTENCE,
            "--scene",
            r#"{"objects":["green block","gray block","orange bowl"],"seed":7}"#,
            "--experts",
            "--json",
            "-l",
            &format!("tcp/127.0.0.1:{port}"),
        ])
        .arg("--record")
        .arg(temp_dir("ask-run").join("run.mcap"))
        .stdin(std::process::Stdio::null())
        .output()
        .expect("sayzen run");
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    let reason = v["plan"]["state"]["reason"].as_str().unwrap_or_default();
    assert!(
        reason.starts_with("refused: no option was chosen for \"")
            && reason.contains("do you mean: 1. pick up the"),
        "{v}"
    );
}
