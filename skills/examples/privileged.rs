//! Diagnostic: a pick policy whose keypoint 0 is the block's *true* image position, in
//! training and in closed loop. If it succeeds, the control half of the network is
//! sound and perception precision is what the learned pick lacks.
//!
//! `cargo run --release -p sayzen-skills --example privileged -- 1500 50`
use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::{Rng, SeedableRng};
use sayzen_schemas::Header;
use sayzen_sim::{SimConfig, World};
use sayzen_skills::data::{self, demonstrate, Colours, Paraphraser, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::features::{self, from_bin, MAX_STEP};
use sayzen_skills::policy::{self, Policy, PolicyConfig, Variant};
use sayzen_skills::train::{fresh, keep_freed_memory, learning_rate, Dataset, TrainConfig};

fn main() -> candle_core::Result<()> {
    keep_freed_memory();
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1500);
    let evals: u64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(50);
    let phrases = Paraphraser::new();
    let cfg = SimConfig::default();
    let eps: Vec<_> = (0..2000u64)
        .filter_map(|s| {
            let noise = if s % 2 == 0 { 0.3 } else { 0.0 };
            demonstrate(
                &cfg,
                s,
                Skill::Pick,
                Colours::Training,
                &phrases,
                60,
                data::Variation {
                    noise,
                    repaint: false,
                },
            )
        })
        .collect();
    let mut data = Dataset::from_episodes(&eps, 64);
    drop(eps);
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    data.embeddings = data.texts.iter().map(|t| enc.embed(t).unwrap()).collect();
    let (pol, params) = fresh(&PolicyConfig::new(Variant::Film), 0)?;
    let tc = TrainConfig {
        steps,
        ..Default::default()
    };
    let mut opt = AdamW::new(
        params.vars(),
        ParamsAdamW {
            lr: tc.lr,
            weight_decay: tc.weight_decay,
            ..Default::default()
        },
    )?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for step in 0..steps {
        opt.set_learning_rate(learning_rate(&tc, step));
        let idx: Vec<usize> = (0..64).map(|_| rng.gen_range(0..data.len())).collect();
        let b = data.batch(&idx, &PolicyConfig::new(Variant::Film), &Device::Cpu)?;
        let (logits, _) =
            pol.forward_parts(&b.image, &b.proprio, &b.cond, Some(&b.targets.target))?;
        let l = policy::loss(&logits, &b.targets)?;
        opt.backward_step(&l.total)?;
        if step % 250 == 0 {
            eprintln!("step {step} action {:.3}", l.action);
        }
    }
    for mean in [false, true] {
        let mut ok = 0;
        for seed in 0..evals {
            ok += one_pick(&pol, &enc, &phrases, (1u64 << 40) + seed, mean)? as u32;
        }
        let how = if mean { "expected value" } else { "argmax" };
        println!("privileged keypoint, {how} decoding: {ok}/{evals} picks");
    }
    Ok(())
}

/// One closed-loop pick of episode `seed` with the block's true image position given.
fn one_pick(
    pol: &Policy,
    enc: &Encoder,
    phrases: &Paraphraser,
    seed: u64,
    mean: bool,
) -> candle_core::Result<bool> {
    let scene = data::scene(seed, Colours::Training);
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let (x, task) = data::task_of(&scene, Skill::Pick, &mut r);
    let mut world = World::new(SimConfig::default(), &scene).unwrap();
    let text = phrases.draw(&task, &mut r);
    let e = enc.embed(&text).unwrap();
    let dev = Device::Cpu;
    let cond = Tensor::from_vec(e.clone(), (1, e.len()), &dev)?;
    for _ in 0..60 {
        let obs = world.observe(Header::new("p"));
        let f = features::frame(&obs, (64, 64)).unwrap();
        let mut im = Vec::new();
        f.push_image(&mut im);
        let t = data::target_in_image(&world, &task).unwrap_or([0.0, 0.0]);
        let (logits, _) = pol.forward_parts(
            &Tensor::from_vec(im, (1, 4, 64, 64), &dev)?,
            &Tensor::from_vec(f.proprio.to_vec(), (1, 7), &dev)?,
            &cond,
            Some(&Tensor::from_vec(t.to_vec(), (1, 2), &dev)?),
        )?;
        let d = Policy::decode(&logits)?.remove(0);
        if d.terminate > 0.5 {
            break;
        }
        let v = |k: usize| {
            if mean {
                ((d.expected[k] as f64 + 0.5) / features::BINS as f64 * 2.0 - 1.0) * MAX_STEP[k]
            } else {
                from_bin(d.bins[k], MAX_STEP[k])
            }
        };
        world.step(&sayzen_schemas::Action {
            header: Header::new("p"),
            dx: v(0),
            dy: v(1),
            dz: v(2),
            dyaw: v(3),
            suction: d.suction > 0.5,
        });
    }
    for _ in 0..5 {
        let s = world.state(Header::new("p")).held.is_some();
        world.step(&sayzen_schemas::Action {
            suction: s,
            ..Default::default()
        });
    }
    Ok(task.goal(&x).holds(&world.state(Header::new("p"))))
}
