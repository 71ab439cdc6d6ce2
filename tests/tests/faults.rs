//! Faults with real processes on loopback, the test's own session as the hub every
//! actor connects to, one scenario a test:
//! - a skill actor killed mid-goal: the planner sees it through liveliness, fails the
//!   step with that reason, and the next step (the pick again, or the place when the
//!   block was already grasped) runs on the other live instance;
//! - the recorder restarted: a new file, the other actors undisturbed;
//! - the planner killed and restarted: finished and running plans' status kept;
//! - the sim killed: the running plan fails with a reason, nothing hangs;
//! - a plan cancelled mid-step: its goal is cancelled at the skill, the plan ends
//!   cancelled.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use sayzen::bus::{self, Subscriber};
use sayzen_schemas::{
    decode, ActorStatus, CancelRequest, Header, Keys, Outcome, PlanEvent, PlanEventKind, PlanState,
    PlanStatus, RecorderStatus, SkillResult,
};
use sayzen_tests::{alive, free_port, hub, instruct, sayzen_bin, temp_dir, wait_for, Procs};
use zenoh::Session;

/// One scenario's hub session, its view of `planner/events`, and its actor processes.
struct Scenario {
    hub: Session,
    events: Subscriber,
    procs: Procs,
    keys: Keys,
    ep: String,
    dir: PathBuf,
}

impl Scenario {
    async fn new(name: &str) -> Scenario {
        let ep = format!("tcp/127.0.0.1:{}", free_port());
        let keys = Keys::new("bot").unwrap();
        let hub = hub(&ep).await;
        let events = bus::subscriber(&hub, keys.planner_events()).await.unwrap();
        Scenario {
            hub,
            events,
            procs: Procs::default(),
            keys,
            ep,
            dir: temp_dir(name),
        }
    }

    fn path(&self, file: &str) -> String {
        self.dir.join(file).to_string_lossy().to_string()
    }

    /// `sayzen ARGS` as `name`, connected to the hub.
    fn spawn(&mut self, name: &str, args: &[&str]) {
        let e = ["-e", self.ep.as_str(), "-l", "tcp/127.0.0.1:0"];
        let all: Vec<&str> = args.iter().copied().chain(e).collect();
        self.procs.spawn(name, &all, &self.dir);
    }

    /// Sim, skills (scripted) and a planner keeping its plans in `state`.
    async fn start(&mut self, state: &str) {
        self.spawn("sim", &["sim", "--speed", "1"]);
        self.spawn("skills", &["skills", "--experts"]);
        self.spawn("planner", &["planner", "--state", state]);
        self.ready().await;
    }

    /// Until the planner answers and the sim is alive.
    async fn ready(&self) {
        let (hub, keys) = (&self.hub, &self.keys);
        wait_for("planner", 60, async || {
            bus::get::<ActorStatus>(hub, &keys.actor_status("planner"), Duration::from_secs(1))
                .await
                .ok()
        })
        .await;
        wait_for("sim", 30, async || {
            (!alive(hub, keys, "sim").await.is_empty()).then_some(())
        })
        .await;
    }

    async fn instruct(&self, text: &str, success: &[&str]) -> String {
        instruct(&self.hub, &self.keys, text, success).await
    }

    /// The next event of `plan`, within `secs`.
    async fn next_event(&self, plan: &str, secs: u64) -> PlanEvent {
        let deadline = Instant::now() + Duration::from_secs(secs);
        loop {
            let s = tokio::time::timeout_at(deadline.into(), self.events.recv_async())
                .await
                .unwrap_or_else(|_| panic!("no event of plan {plan} within {secs} s"))
                .expect("events");
            let ev: PlanEvent =
                decode(s.key_expr().as_str(), &s.payload().to_bytes()).expect("event");
            if ev.plan_id == plan {
                return ev;
            }
        }
    }

    async fn until_done(&self, plan: &str) -> PlanState {
        loop {
            if let PlanEventKind::PlanDone { state } = self.next_event(plan, 120).await.kind {
                return state;
            }
        }
    }

    async fn plans(&self) -> Vec<PlanStatus> {
        bus::get_all(
            &self.hub,
            &self.keys.planner_plan("*"),
            Duration::from_secs(5),
        )
        .await
        .unwrap_or_default()
    }
}

/// Runs one scenario, one at a time: each starts a whole stack and kills part of it, and
/// the detection times it prints are the stack's own, not four others' competing for the
/// same two cores. (A lock poisoned by a failed scenario still serialises the rest.)
fn run(f: impl std::future::Future<Output = ()>) {
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(f)
}

/// The next step after the kill runs on the live instance: a retry of the pick, or, when
/// the killed pick had already grasped the block (the world shows it held; under load
/// the kill lands later in the goal), the place. Before the planner read a failed step's
/// effect off the world, that second case ended the plan "stuck" (the model, shown no
/// pick, gave the place 0.002), about one run in ten here and in CI.
#[test]
fn a_killed_skill_instance_fails_its_step_and_the_plan_goes_on_without_it() {
    run(async {
        let mut s = Scenario::new("faults-skill").await;
        s.spawn("sim", &["sim", "--speed", "1"]);
        // Two instances of the skills, in two processes.
        s.spawn("skills-a", &["skills", "--experts"]);
        let (hub, keys) = (s.hub.clone(), s.keys.clone());
        let first = wait_for("skills-a", 30, async || {
            let a = alive(&hub, &keys, "skills-pick").await;
            (a.len() == 1).then(|| a[0].clone())
        })
        .await;
        s.spawn("skills-b", &["skills", "--experts"]);
        let second = wait_for("skills-b", 30, async || {
            let a = alive(&hub, &keys, "skills-pick").await;
            (a.len() == 2).then(|| a.into_iter().find(|z| *z != first).unwrap())
        })
        .await;
        s.spawn("planner", &["planner", "--state", "none"]);
        s.ready().await;
        // Kill the pick instance that took the first goal, a second into it.
        let plan = s
            .instruct(
                "put the blue block in the green bowl",
                &["in(blue block, green bowl)"],
            )
            .await;
        let took = loop {
            if let PlanEventKind::StepStarted {
                index: 0,
                instance: Some(i),
                ..
            } = s.next_event(&plan, 60).await.kind
            {
                break i;
            }
        };
        tokio::time::sleep(Duration::from_secs(1)).await;
        assert!(took == first || took == second, "{took}");
        let victim = if took == first {
            "skills-a"
        } else {
            "skills-b"
        };
        let killed_at = Instant::now();
        s.procs.kill(victim);
        let (detected, reason) = loop {
            if let PlanEventKind::StepFinished {
                index: 0,
                outcome,
                reason,
            } = s.next_event(&plan, 30).await.kind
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
        let mut next = String::new();
        let retried = loop {
            match s.next_event(&plan, 60).await.kind {
                PlanEventKind::StepStarted {
                    instance: Some(i), ..
                } => break i,
                PlanEventKind::PlanDone { state } => {
                    panic!("the plan ended before its next step: {state}")
                }
                PlanEventKind::StepChosen { step, history, .. } => {
                    eprintln!("chosen after the failure: {} after {history:?}", step.text);
                    next = step.text;
                }
                _ => {}
            }
        };
        assert!(
            next == "pick up the blue block" || next == "place it in the green bowl",
            "{next}"
        );
        assert_ne!(retried, took, "the next step went to the dead instance");
        assert_eq!(s.until_done(&plan).await, PlanState::Succeeded);
        let _ = s.hub.close().await;
    });
}

#[test]
fn a_restarted_recorder_writes_a_new_file_and_the_others_go_on() {
    run(async {
        let mut s = Scenario::new("faults-recorder").await;
        let (rec1, rec2) = (s.path("first.mcap"), s.path("second.mcap"));
        s.spawn("recorder", &["recorder", "--out", &rec1]);
        s.start("none").await;
        let plan1 = s
            .instruct(
                "put the blue block in the green bowl",
                &["in(blue block, green bowl)"],
            )
            .await;
        assert_eq!(s.until_done(&plan1).await, PlanState::Succeeded);
        s.procs.stop("recorder");
        s.spawn("recorder2", &["recorder", "--out", &rec2]);
        let (hub, keys) = (s.hub.clone(), s.keys.clone());
        wait_for("recorder2", 30, async || {
            bus::get::<RecorderStatus>(&hub, &keys.recorder_status(), Duration::from_secs(1))
                .await
                .ok()
        })
        .await;
        let plan2 = s
            .instruct("pick up the red block", &["held(red block)"])
            .await;
        assert_eq!(s.until_done(&plan2).await, PlanState::Succeeded);
        s.procs.stop("recorder2");
        for file in [&rec1, &rec2] {
            let out = Command::new(sayzen_bin())
                .args(["inspect", "--json", file])
                .output()
                .unwrap();
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v["truncated"], false, "{file}: {v}");
            assert!(
                v["channels"].to_string().contains("planner/events"),
                "{file}: {v}"
            );
        }
        let _ = s.hub.close().await;
    });
}

#[test]
fn a_restarted_planner_keeps_its_finished_and_running_plans() {
    run(async {
        let mut s = Scenario::new("faults-planner").await;
        let state = s.path("planner.jsonl");
        s.start(&state).await;
        let done = s
            .instruct("pick up the red block", &["held(red block)"])
            .await;
        assert_eq!(s.until_done(&done).await, PlanState::Succeeded);
        // Kill the planner while a plan runs, and start it again on the same state: at
        // the plan's start (its status is kept before the event goes out), while its
        // look-ahead runs (the planner scores a step in well under a second now, so a
        // fixed wait can outlast the plan).
        let running = s.instruct("put the red block in the green bowl", &[]).await;
        loop {
            if let PlanEventKind::PlanStarted { .. } = s.next_event(&running, 30).await.kind {
                break;
            }
        }
        s.procs.kill("planner");
        s.spawn("planner2", &["planner", "--state", &state]);
        let kept = loop {
            let ps = s.plans().await;
            if !ps.is_empty() {
                break ps;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        };
        let state_of = |id: &str| {
            kept.iter()
                .find(|s| s.plan_id == id)
                .map(|s| s.state.clone())
        };
        assert_eq!(state_of(&done), Some(PlanState::Succeeded), "{kept:?}");
        match state_of(&running) {
            Some(PlanState::Failed { reason }) => {
                assert!(reason.contains("planner stopped"), "{reason}")
            }
            other => panic!("the running plan after the restart: {other:?}"),
        }
        let one: PlanStatus = bus::get(&s.hub, &s.keys.planner_plan(&done), Duration::from_secs(5))
            .await
            .unwrap();
        assert!(one.steps.len() >= 2, "the steps were kept: {one:?}");
        let _ = s.hub.close().await;
    });
}

#[test]
fn a_killed_sim_fails_the_running_plan_cleanly() {
    run(async {
        let mut s = Scenario::new("faults-sim").await;
        s.start("none").await;
        let plan = s
            .instruct("put the blue block in the green bowl", &[])
            .await;
        loop {
            if let PlanEventKind::StepStarted { .. } = s.next_event(&plan, 60).await.kind {
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
        let killed_at = Instant::now();
        s.procs.kill("sim");
        let state = s.until_done(&plan).await;
        let took = killed_at.elapsed();
        match &state {
            PlanState::Failed { reason } => assert!(reason.contains("sim"), "{reason}"),
            other => panic!("{other:?}"),
        }
        eprintln!(
            "the plan failed {:.0} ms after the sim was killed: {state}",
            took.as_secs_f64() * 1e3
        );
        // The planner still answers.
        let st: PlanStatus = bus::get(&s.hub, &s.keys.planner_plan(&plan), Duration::from_secs(5))
            .await
            .unwrap();
        assert_eq!(st.state, state);
        let _ = s.hub.close().await;
    });
}

#[test]
fn a_plan_cancelled_mid_step_cancels_its_goal_and_ends_cancelled() {
    run(async {
        let mut s = Scenario::new("faults-cancel").await;
        s.start("none").await;
        // Subscribed before the plan starts: the cancel reaches the skill through the
        // planner, on another link than this session's subscription, so a subscription
        // declared after the step started could reach the skill after its result.
        let results = bus::subscriber(&s.hub, s.keys.skill_result("pick", "*"))
            .await
            .unwrap();
        let plan = s
            .instruct("put the blue block in the green bowl", &[])
            .await;
        let goal = loop {
            if let PlanEventKind::StepStarted { goal_id, .. } = s.next_event(&plan, 60).await.kind {
                break goal_id;
            }
        };
        let cancel = CancelRequest {
            header: Header::new("test"),
            id: plan.clone(),
        };
        let key = s.keys.planner_cancel();
        let _: CancelRequest = bus::request(&s.hub, &key, &cancel, Duration::from_secs(10))
            .await
            .expect("the planner takes the cancel");
        let mut step_end = None;
        let state = loop {
            match s.next_event(&plan, 30).await.kind {
                PlanEventKind::StepFinished { outcome, .. } => step_end = Some(outcome),
                PlanEventKind::PlanDone { state } => break state,
                _ => {}
            }
        };
        assert_eq!(step_end, Some(Outcome::Cancelled));
        assert_eq!(state, PlanState::Cancelled);
        // The skill stopped the goal, and says so.
        let sample = tokio::time::timeout(Duration::from_secs(10), results.recv_async())
            .await
            .expect("the pick's result within 10 s")
            .unwrap();
        let r: SkillResult =
            decode(sample.key_expr().as_str(), &sample.payload().to_bytes()).unwrap();
        assert_eq!(r.goal_id, goal, "{r:?}");
        assert_eq!(r.outcome, Outcome::Cancelled, "{r:?}");
        let st: PlanStatus = bus::get(&s.hub, &s.keys.planner_plan(&plan), Duration::from_secs(5))
            .await
            .unwrap();
        assert_eq!(st.state, PlanState::Cancelled);
        let _ = s.hub.close().await;
    });
}
