//! Control ticks per second of the world, camera off and on, in one process.
//!
//! The actions are recorded once from the scripted experts doing "pick up the blue block"
//! then "place it in the green bowl" (contacts, suction, a carried block), then replayed
//! on a fresh world in each timed loop, so every row steps the same motion. Rows:
//! physics + IK only; + the observation with its 64×64 RGB-D ray-cast image; + JSON
//! encoding of that observation (what the sim actor does every tick); the camera render
//! alone. Single-threaded.
//!
//! `cargo bench -p sayzen-sim --bench sim [-- --quick]`

use std::time::Instant;

use sayzen_schemas::{encode, Action, Header, SceneSpec};
use sayzen_sim::experts::{Expert, Step, Task};
use sayzen_sim::{CameraConfig, SimConfig, World};

fn scene() -> SceneSpec {
    SceneSpec {
        objects: [
            "blue block",
            "red block",
            "yellow block",
            "green bowl",
            "red bowl",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        seed: 3,
        poses: None,
    }
}

/// The expert's actions for pick-then-place, recorded on a world without camera.
fn script() -> Vec<Action> {
    let mut world = World::new(SimConfig::without_camera(), &scene()).expect("scene");
    let mut actions = Vec::new();
    for task in [
        Task::Pick("blue block".into()),
        Task::PlaceIn("green bowl".into()),
    ] {
        let mut expert = Expert::new(task);
        for _ in 0..400 {
            match expert.act(&world.state(Header::new("bench"))) {
                Step::Act(a) => {
                    world.step(&a);
                    actions.push(a);
                }
                _ => break,
            }
        }
    }
    actions
}

/// Fresh worlds per timed round (world building is not timed).
const REPEATS: usize = 20;

#[derive(Clone, Copy)]
enum Row {
    Physics,
    Observe,
    ObserveEncode,
    RenderOnly,
}

/// Ticks per second of `row` over `rounds` passes of the script; the best pass.
fn measure(row: Row, camera: Option<CameraConfig>, actions: &[Action], rounds: usize) -> f64 {
    let cfg = SimConfig {
        camera,
        ..SimConfig::default()
    };
    let mut best = 0.0f64;
    let mut sink = 0usize;
    for _ in 0..rounds {
        let mut elapsed = 0.0;
        for _ in 0..REPEATS {
            let mut world = World::new(cfg.clone(), &scene()).expect("scene");
            let start = Instant::now();
            for a in actions {
                match row {
                    Row::Physics => world.step(a),
                    Row::Observe => {
                        world.step(a);
                        sink += world.observe(Header::new("sim")).tick as usize;
                    }
                    Row::ObserveEncode => {
                        world.step(a);
                        sink += encode(&world.observe(Header::new("sim"))).len();
                    }
                    Row::RenderOnly => sink += world.render().map_or(0, |f| f.rgb.len()),
                }
            }
            elapsed += start.elapsed().as_secs_f64();
        }
        best = best.max((REPEATS * actions.len()) as f64 / elapsed);
    }
    std::hint::black_box(sink);
    best
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let rounds = if quick { 1 } else { 5 };
    let actions = script();
    let hz = SimConfig::default().control_hz;
    let cam = |side: u32| {
        Some(CameraConfig {
            width: side,
            height: side,
            ..CameraConfig::default()
        })
    };
    println!(
        "{} ticks of pick + place ({REPEATS} fresh worlds per round), {} physics steps per tick, control {hz} Hz; best of {rounds} rounds",
        actions.len(),
        SimConfig::default().substeps
    );
    println!("| what | camera | ticks/s (renders/s) | real-time factor |");
    println!("|---|---|---|---|");
    let rows: [(&str, Row, Option<CameraConfig>, &str); 6] = [
        ("step (physics + IK)", Row::Physics, None, "off"),
        ("step + observe", Row::Observe, cam(64), "64×64"),
        (
            "step + observe + JSON encode",
            Row::ObserveEncode,
            cam(64),
            "64×64",
        ),
        ("render only", Row::RenderOnly, cam(64), "64×64"),
        ("step + observe", Row::Observe, cam(128), "128×128"),
        ("render only", Row::RenderOnly, cam(128), "128×128"),
    ];
    for (what, row, camera, label) in rows {
        let tps = measure(row, camera, &actions, rounds);
        let rtf = match row {
            Row::RenderOnly => "—".to_string(),
            _ => format!("{:.0}×", tps / hz),
        };
        println!("| {what} | {label} | {tps:.0} | {rtf} |");
    }
}
