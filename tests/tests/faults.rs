//! Faults with real processes on loopback, the test's own session as the hub every
//! actor connects to:
//! - a skill actor killed mid-goal: the planner sees it through liveliness, fails the
//!   step with that reason, and the retry runs on the other live instance;
//! - the recorder restarted: a new file, the other actors undisturbed;
//! - the planner killed and restarted: finished and running plans' status kept;
//! - the sim killed: the running plan fails with a reason, nothing hangs.

use std::process::Command;
use std::time::{Duration, Instant};

use sayzen::bus;
use sayzen_schemas::{
    decode, ActorStatus, Keys, Outcome, PlanEvent, PlanEventKind, PlanState, PlanStatus,
};
use sayzen_tests::{alive, free_port, hub, instruct, sayzen_bin, temp_dir, wait_for, Procs};
use zenoh::Session;

/// The next event of `plan`, within `secs`.
async fn next_event(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    plan: &str,
    secs: u64,
) -> PlanEvent {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let s = tokio::time::timeout_at(deadline.into(), sub.recv_async())
            .await
            .unwrap_or_else(|_| panic!("no event of plan {plan} within {secs} s"))
            .expect("events");
        let ev: PlanEvent = decode(s.key_expr().as_str(), &s.payload().to_bytes()).expect("event");
        if ev.plan_id == plan {
            return ev;
        }
    }
}

async fn until_done(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    plan: &str,
) -> PlanState {
    loop {
        if let PlanEventKind::PlanDone { state } = next_event(sub, plan, 120).await.kind {
            return state;
        }
    }
}

async fn plans(s: &Session, keys: &Keys) -> Vec<PlanStatus> {
    bus::get_all(s, &keys.planner_plan("*"), Duration::from_secs(5))
        .await
        .unwrap_or_default()
}

#[test]
fn skill_recorder_and_planner_faults_are_survived() {
    let dir = temp_dir("faults");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let keys = Keys::new("bot").unwrap();
    let state = dir.join("planner.jsonl");
    let state_s = state.to_string_lossy().to_string();
    let rec1 = dir.join("first.mcap").to_string_lossy().to_string();
    let rec2 = dir.join("second.mcap").to_string_lossy().to_string();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let hub = hub(&ep).await;
        let events = hub.declare_subscriber(keys.planner_events()).await.unwrap();
        let mut p = Procs(Vec::new());
        let e = ["-e", ep.as_str(), "-l", "tcp/127.0.0.1:0"];
        let with = |a: &[&str]| -> Vec<String> {
            a.iter().chain(e.iter()).map(|s| s.to_string()).collect()
        };
        let spawn = |p: &mut Procs, name: &str, a: &[&str]| {
            let args = with(a);
            p.spawn(
                name,
                &args.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
                &dir,
            );
        };
        spawn(&mut p, "sim", &["sim", "--speed", "1"]);
        // Two instances of the skills, in two processes.
        spawn(&mut p, "skills-a", &["skills", "--experts"]);
        let first = wait_for("skills-a", 30, async || {
            let a = alive(&hub, &keys, "skills-pick").await;
            (a.len() == 1).then(|| a[0].clone())
        })
        .await;
        spawn(&mut p, "skills-b", &["skills", "--experts"]);
        let second = wait_for("skills-b", 30, async || {
            let a = alive(&hub, &keys, "skills-pick").await;
            (a.len() == 2).then(|| a.into_iter().find(|z| *z != first).unwrap())
        })
        .await;
        spawn(&mut p, "planner", &["planner", "--state", &state_s]);
        spawn(&mut p, "recorder", &["recorder", "--out", &rec1]);
        wait_for("planner", 60, async || {
            bus::get::<ActorStatus>(&hub, &keys.actor_status("planner"), Duration::from_secs(1))
                .await
                .ok()
        })
        .await;
        wait_for("sim", 30, async || {
            (!alive(&hub, &keys, "sim").await.is_empty()).then_some(())
        })
        .await;

        // 1. Kill the pick instance that took the first goal, a second into it.
        let plan1 = instruct(
            &hub,
            &keys,
            "put the blue block in the green bowl",
            &["in(blue block, green bowl)"],
        )
        .await;
        let took = loop {
            if let PlanEventKind::StepStarted {
                index: 0,
                instance: Some(i),
                ..
            } = next_event(&events, &plan1, 60).await.kind
            {
                break i;
            }
        };
        tokio::time::sleep(Duration::from_secs(1)).await;
        let victim = if took == first {
            "skills-a"
        } else {
            "skills-b"
        };
        assert!(took == first || took == second, "{took}");
        let killed_at = Instant::now();
        p.kill(victim);
        let (detected, reason) = loop {
            if let PlanEventKind::StepFinished {
                index: 0,
                outcome,
                reason,
            } = next_event(&events, &plan1, 30).await.kind
            {
                assert_eq!(outcome, Outcome::Failed);
                break (killed_at.elapsed(), reason.unwrap_or_default());
            }
        };
        assert!(reason.contains("is gone"), "{reason}");
        eprintln!(
            "a killed skill actor was seen gone after {:.0} ms: {reason}",
            detected.as_secs_f64() * 1e3
        );
        let retried = loop {
            if let PlanEventKind::StepStarted {
                instance: Some(i), ..
            } = next_event(&events, &plan1, 60).await.kind
            {
                break i;
            }
        };
        assert_ne!(retried, took, "the retry went to the dead instance");
        assert_eq!(until_done(&events, &plan1).await, PlanState::Succeeded);

        // 2. Restart the recorder: a new file; the others go on.
        p.stop("recorder");
        spawn(&mut p, "recorder2", &["recorder", "--out", &rec2]);
        wait_for("recorder2", 30, async || {
            bus::get::<sayzen_schemas::RecorderStatus>(
                &hub,
                &keys.recorder_status(),
                Duration::from_secs(1),
            )
            .await
            .ok()
        })
        .await;
        let plan2 = instruct(&hub, &keys, "pick up the red block", &["held(red block)"]).await;
        assert_eq!(until_done(&events, &plan2).await, PlanState::Succeeded);
        p.stop("recorder2");
        for (file, complete_with) in [(&rec1, "planner/events"), (&rec2, "planner/events")] {
            let out = Command::new(sayzen_bin())
                .args(["inspect", "--json", file])
                .output()
                .unwrap();
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v["truncated"], false, "{file}: {v}");
            assert!(
                v["channels"].to_string().contains(complete_with),
                "{file}: {v}"
            );
        }

        // 3. Kill the planner while a plan runs, and start it again on the same state.
        // An instruction this planner has not scored before (it answers a step it has
        // scored lately from memory), so that 300 ms in it is still planning.
        let plan3 = instruct(&hub, &keys, "put the red block in the green bowl", &[]).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        p.kill("planner");
        spawn(&mut p, "planner2", &["planner", "--state", &state_s]);
        let kept = wait_for("the restarted planner", 60, async || {
            let ps = plans(&hub, &keys).await;
            (!ps.is_empty()).then_some(ps)
        })
        .await;
        let state_of = |id: &str| {
            kept.iter()
                .find(|s| s.plan_id == id)
                .map(|s| s.state.clone())
        };
        assert_eq!(state_of(&plan1), Some(PlanState::Succeeded), "{kept:?}");
        assert_eq!(state_of(&plan2), Some(PlanState::Succeeded));
        match state_of(&plan3) {
            Some(PlanState::Failed { reason }) => {
                assert!(reason.contains("planner stopped"), "{reason}")
            }
            s => panic!("plan 3 after the restart: {s:?}"),
        }
        let one: PlanStatus = bus::get(&hub, &keys.planner_plan(&plan1), Duration::from_secs(5))
            .await
            .unwrap();
        assert!(one.steps.len() >= 3, "the steps were kept: {one:?}");
        let _ = hub.close().await;
    });
}

#[test]
fn a_killed_sim_fails_the_running_plan_cleanly() {
    let dir = temp_dir("sim-killed");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let keys = Keys::new("bot").unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let hub = hub(&ep).await;
        let events = hub.declare_subscriber(keys.planner_events()).await.unwrap();
        let mut p = Procs(Vec::new());
        for (name, args) in [
            ("sim", vec!["sim", "--speed", "1"]),
            ("skills", vec!["skills", "--experts"]),
            ("planner", vec!["planner", "--state", "none"]),
        ] {
            let args: Vec<&str> = args
                .into_iter()
                .chain(["-e", ep.as_str(), "-l", "tcp/127.0.0.1:0"])
                .collect();
            p.spawn(name, &args, &dir);
        }
        wait_for("planner", 60, async || {
            bus::get::<ActorStatus>(&hub, &keys.actor_status("planner"), Duration::from_secs(1))
                .await
                .ok()
        })
        .await;
        wait_for("sim", 30, async || {
            (!alive(&hub, &keys, "sim").await.is_empty()).then_some(())
        })
        .await;
        let _ = p.pid("sim");
        let plan = instruct(&hub, &keys, "put the blue block in the green bowl", &[]).await;
        loop {
            if let PlanEventKind::StepStarted { .. } = next_event(&events, &plan, 60).await.kind {
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
        let killed_at = Instant::now();
        p.kill("sim");
        let state = until_done(&events, &plan).await;
        let took = killed_at.elapsed();
        match &state {
            PlanState::Failed { reason } => assert!(reason.contains("sim"), "{reason}"),
            s => panic!("{s:?}"),
        }
        eprintln!(
            "the plan failed {:.0} ms after the sim was killed: {state:?}",
            took.as_secs_f64() * 1e3
        );
        // The planner still answers.
        let st: PlanStatus = bus::get(&hub, &keys.planner_plan(&plan), Duration::from_secs(5))
            .await
            .unwrap();
        assert_eq!(st.state, state);
        let _ = hub.close().await;
    });
}
