use sayzen_sim::SimConfig;
use sayzen_skills::data::{demonstrate, Colours, Paraphraser, Skill};
use sayzen_skills::encoder::Encoder;
use sayzen_skills::runner::SkillPolicy;
fn main() -> candle_core::Result<()> {
    let path = std::env::args().nth(1).unwrap();
    let pol = SkillPolicy::load(std::path::Path::new(&path))?;
    let enc = Encoder::from_cache().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    let phrases = Paraphraser::new();
    for seed in 5000u64..5006 {
        let ep = demonstrate(
            &SimConfig::default(),
            seed,
            Skill::Pick,
            Colours::Training,
            &phrases,
            60,
            0.0,
        )
        .unwrap();
        let e = enc.embed(&ep.samples[0].text).unwrap();
        let cond = pol.condition(&ep.task, &e);
        println!("episode {seed}: {} ({:?})", ep.samples[0].text, ep.task);
        for (t, s) in ep.samples.iter().enumerate() {
            let (a, done) = pol.act(&s.obs, &cond)?;
            let f = sayzen_skills::features::frame(&s.obs, (64, 64)).unwrap();
            let mut im = Vec::new();
            f.push_image(&mut im);
            let dev = candle_core::Device::Cpu;
            let (_, kp) = pol.network().forward_with_keypoints(
                &candle_core::Tensor::from_vec(im, (1, 4, 64, 64), &dev)?,
                &candle_core::Tensor::from_vec(f.proprio.to_vec(), (1, 7), &dev)?,
                &candle_core::Tensor::from_vec(cond.clone(), (1, cond.len()), &dev)?,
            )?;
            let kp = kp.to_vec2::<f32>()?[0].clone();
            print!("kp [{:.2}, {:.2}] ", kp[0], kp[1]);
            println!("t{t:02} label ({:+.3},{:+.3},{:+.3}) s{} | policy ({:+.3},{:+.3},{:+.3}) s{} term {:.2} | target {:?} tip {:?}",
                s.action.dx, s.action.dy, s.action.dz, s.action.suction as u8, a.dx, a.dy, a.dz, a.suction as u8, done,
                s.target.map(|t| [(t[0]*100.0).round()/100.0, (t[1]*100.0).round()/100.0]),
                s.obs.ee_pose.position.map(|v| (v*1000.0).round()/1000.0));
        }
    }
    // Closed loop.
    for seed in 9000u64..9003 {
        let scene = sayzen_skills::data::scene(seed, Colours::Training);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        let (x, task) = sayzen_skills::data::task_of(&scene, Skill::Pick, &mut rng);
        let mut world = sayzen_sim::World::new(SimConfig::default(), &scene).unwrap();
        let text = task.text();
        let cond = pol.condition(&task, &enc.embed(&text).unwrap());
        println!("closed loop {seed}: {text}");
        for t in 0..25 {
            let obs = world.observe(sayzen_schemas::Header::new("x"));
            let (a, done) = pol.act(&obs, &cond)?;
            let target = sayzen_skills::data::target_in_image(&world, &task);
            let st = world.state(sayzen_schemas::Header::new("x"));
            let bp = st
                .objects
                .iter()
                .find(|o| o.name == x)
                .unwrap()
                .pose
                .position;
            println!("t{t:02} act ({:+.3},{:+.3},{:+.3}) s{} term {:.2} tip {:?} block {:?} target {:?} held {:?}",
                a.dx, a.dy, a.dz, a.suction as u8, done,
                obs.ee_pose.position.map(|v| (v*1000.0).round()/1000.0),
                bp.map(|v| (v*1000.0).round()/1000.0), target, st.held);
            if done > 0.5 {
                break;
            }
            world.step(&a);
        }
    }
    Ok(())
}

#[allow(dead_code)]
fn unused() {}
