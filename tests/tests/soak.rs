//! A soak: instructions back to back against sim, skills and planner processes, the scene
//! reset before each; the resident memory and thread count of every actor process
//! sampled after each instruction. `SAYZEN_SOAK=200` for the figure in
//! docs/RELIABILITY.md (CI: 6); `SAYZEN_SOAK_CSV=FILE` writes the curve. It asserts
//! that no process's resident memory grows by 10% or more after warm-up (the first fifth
//! of the run), that threads do not grow, and that most instructions succeed.

use std::time::{Duration, Instant};

use sayzen::bus;
use sayzen_schemas::{
    ActorStatus, EpisodeSpec, Header, InstructReply, Instruction, Keys, PlanEvent, PlanEventKind,
    PlanState, SceneSpec, WorldState,
};
use sayzen_tests::{free_port, hub, temp_dir, Procs};

/// (resident kB, threads) of a process.
fn mem(pid: u32) -> (u64, u64) {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |name: &str| {
        s.lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("Threads:"))
}

/// Instruction index, (resident kB, threads) per process, succeeded, seconds.
type Row = (usize, Vec<(u64, u64)>, bool, f64);

#[test]
fn instructions_back_to_back_do_not_grow_memory() {
    let n: usize = std::env::var("SAYZEN_SOAK")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6);
    let dir = temp_dir("soak");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let keys = Keys::new("bot").unwrap();
    let mut procs = Procs::default();
    for (name, args) in [
        ("sim", vec!["sim", "--speed", "10"]),
        ("skills", vec!["skills", "--experts"]),
        ("planner", vec!["planner", "--state", "none"]),
    ] {
        let args: Vec<&str> = args
            .into_iter()
            .chain(["-e", ep.as_str(), "-l", "tcp/127.0.0.1:0"])
            .collect();
        procs.spawn(name, &args, &dir);
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let mut rows: Vec<Row> = Vec::new();
    rt.block_on(async {
        let hub = hub(&ep).await;
        let events = hub.declare_subscriber(keys.planner_events()).await.unwrap();
        let t = Instant::now();
        while bus::get::<ActorStatus>(&hub, &keys.actor_status("planner"), Duration::from_secs(1))
            .await
            .is_err()
        {
            assert!(t.elapsed() < Duration::from_secs(60), "no planner");
        }
        let scene = SceneSpec {
            objects: vec![
                "red block".into(),
                "blue block".into(),
                "green bowl".into(),
                "yellow bowl".into(),
            ],
            seed: 0,
            poses: None,
        };
        let tasks = [
            (
                "put the blue block in the green bowl",
                "in(blue block, green bowl)",
            ),
            (
                "put the red block in the yellow bowl",
                "in(red block, yellow bowl)",
            ),
            ("pick up the red block", "held(red block)"),
        ];
        for i in 0..n {
            let spec = EpisodeSpec::request(
                Header::new("soak"),
                SceneSpec {
                    seed: i as u64,
                    ..scene.clone()
                },
            );
            let _: WorldState =
                bus::request(&hub, &keys.sim_reset(), &spec, Duration::from_secs(10))
                    .await
                    .unwrap();
            let (text, pred) = tasks[i % tasks.len()];
            let ins = Instruction {
                header: Header::new("soak"),
                text: text.into(),
                success: vec![pred.into()],
            };
            let t0 = Instant::now();
            let r: InstructReply = bus::request(
                &hub,
                &keys.planner_instruct(),
                &ins,
                Duration::from_secs(10),
            )
            .await
            .unwrap();
            let id = r.plan_id.unwrap();
            let state = loop {
                let s = tokio::time::timeout(Duration::from_secs(180), events.recv_async())
                    .await
                    .expect("a plan event within 180 s")
                    .unwrap();
                let ev: PlanEvent = sayzen_schemas::decode("e", &s.payload().to_bytes()).unwrap();
                if ev.plan_id == id {
                    if let PlanEventKind::PlanDone { state } = ev.kind {
                        break state;
                    }
                }
            };
            let m: Vec<(u64, u64)> = procs.0.iter().map(|p| mem(p.child.id())).collect();
            rows.push((
                i,
                m,
                state == PlanState::Succeeded,
                t0.elapsed().as_secs_f64(),
            ));
        }
        let _ = hub.close().await;
    });
    let names: Vec<String> = procs.0.iter().map(|p| p.name.clone()).collect();
    if let Ok(path) = std::env::var("SAYZEN_SOAK_CSV") {
        let mut csv = String::from("instruction,succeeded,seconds");
        for n in &names {
            csv.push_str(&format!(",{n}_rss_kb,{n}_threads"));
        }
        csv.push('\n');
        for (i, m, ok, s) in &rows {
            csv.push_str(&format!("{i},{ok},{s:.2}"));
            for (rss, th) in m {
                csv.push_str(&format!(",{rss},{th}"));
            }
            csv.push('\n');
        }
        std::fs::write(path, csv).unwrap();
    }
    // Growth from the first sample after warm-up (a fifth of the run) to the last.
    let warm = (n / 5).max(1).min(n - 1);
    let succeeded = rows.iter().filter(|r| r.2).count();
    eprintln!("{n} instructions, {succeeded} succeeded");
    for (k, name) in names.iter().enumerate() {
        let (a, b) = (rows[warm].1[k], rows[n - 1].1[k]);
        eprintln!(
            "{name}: resident {} kB after {} instructions, {} kB after {n} ({:+.1}%); threads {} → {}",
            a.0,
            warm + 1,
            b.0,
            100.0 * (b.0 as f64 - a.0 as f64) / a.0.max(1) as f64,
            a.1,
            b.1
        );
        assert!(b.0 > 0, "{name} was not sampled");
        // Resident memory after warm-up may grow by less than a tenth.
        assert!(
            (b.0 as f64) < 1.10 * a.0 as f64,
            "{name}: resident memory grew from {} kB to {} kB after warm-up",
            a.0,
            b.0
        );
        assert!(
            b.1 <= a.1 + 2,
            "{name}: threads grew from {} to {}",
            a.1,
            b.1
        );
    }
    assert!(
        succeeded * 2 >= n,
        "most instructions should succeed: {succeeded}/{n}"
    );
}
