use super::*;
use sayzen_sim::predicates::Zone;

#[test]
fn distractor_scenes_put_a_bowl_of_the_blocks_colour_beside_it() {
    let mut both = [0, 0];
    for seed in 0..60 {
        let s = scene(seed, Colours::Distractor);
        assert_eq!(s, scene(seed, Colours::Distractor), "seeded");
        let (block, bowl) = beside_pair(&s).expect("a pair");
        assert!(!held_out_role(block) && !held_out_role(bowl), "{s:?}");
        assert!(s.objects.iter().all(|o| !held_out_role(o)), "{s:?}");
        let base = scene(seed, Colours::Training);
        assert_eq!(s.objects.len(), base.objects.len());
        // The layout holds, and the pair stands side by side.
        let lay = sayzen_sim::scene::layout(&s).expect("a layout");
        let at = |n: &str| lay.iter().find(|(o, _)| o.name == n).unwrap().1;
        let (p, q) = (at(block), at(bowl));
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        let (rb, rw) = (
            sayzen_sim::scene::footprint(sayzen_schemas::ObjectKind::Block),
            sayzen_sim::scene::footprint(sayzen_schemas::ObjectKind::Bowl),
        );
        let gap = d - rb - rw;
        assert!(
            (0.005..=0.03).contains(&gap),
            "{seed}: {gap:.3} m between them"
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (x, t) = task_of(&s, Skill::Pick, &mut rng);
        assert_eq!((&x, t), (block, Task::Pick(block.clone())));
        let (x, t) = task_of(&s, Skill::Place, &mut rng);
        assert!(x != *block && x.ends_with(" block"));
        assert_eq!(t, Task::PlaceIn(bowl.clone()));
        both[usize::from(base.objects.contains(bowl))] += 1;
    }
    // Both ways of getting the pair occur: a bowl swapped in, and one already there.
    assert!(both[0] > 0 && both[1] > 0, "{both:?}");
    // Other scenes have no pair.
    assert!((0..60).all(|s| beside_pair(&scene(s, Colours::Training)).is_none()));
}

#[test]
fn a_zone_place_has_a_keypoint_target_on_its_side_while_the_block_is_held() {
    let cfg = SimConfig::default();
    let phrases = Paraphraser::new();
    let (mut zones, mut sides) = (0, 0);
    for seed in 0..160 {
        let Some(ep) = demonstrate(
            &cfg,
            seed,
            Skill::Place,
            Colours::Training,
            &phrases,
            60,
            Variation::default(),
        ) else {
            continue;
        };
        let (Task::PlaceAt(zone), true) = (ep.task, ep.success) else {
            continue;
        };
        zones += 1;
        let held: Vec<bool> = ep
            .samples
            .iter()
            .map(|s| s.obs.gripper.holding.is_some())
            .collect();
        assert!(held[0], "a place starts holding");
        for (s, h) in ep.samples.iter().zip(&held) {
            assert_eq!(s.target.is_some(), *h, "a target while held, none after");
        }
        // The camera looks along −y from +y: world +x is image left, +y image down.
        let t = ep.samples[0].target.unwrap();
        let ok = match zone {
            Zone::Left => t[0] > 0.1,
            Zone::Right => t[0] < -0.1,
            Zone::Top => t[1] > 0.1,
            Zone::Bottom => t[1] < -0.1,
            Zone::Middle => t[0].abs() < 0.3,
        };
        sides += ok as u32;
        assert!(ok, "seed {seed}: {zone:?} target at {t:?}");
    }
    assert!(zones >= 8, "{zones} zone places in 160 seeds");
    assert_eq!(sides, zones);
}

#[test]
fn unnamed_colours_stay_away_from_every_named_colour() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..500 {
        let c = unnamed_colour(&mut rng);
        for (name, n) in COLORS {
            let d = c.iter().zip(n).map(|(a, b)| (a - b) * (a - b)).sum::<f32>();
            assert!(d.sqrt() >= UNNAMED_DISTANCE, "{c:?} is near {name}");
        }
    }
}

#[test]
fn repainting_changes_only_what_the_camera_sees_of_unnamed_objects() {
    let cfg = SimConfig::default();
    let phrases = Paraphraser::new();
    let mut changed = 0;
    for seed in 0..12 {
        let run = |repaint| {
            let var = Variation {
                noise: 0.0,
                repaint,
            };
            demonstrate(
                &cfg,
                seed,
                Skill::Pick,
                Colours::Training,
                &phrases,
                60,
                var,
            )
        };
        let (Some(plain), Some(painted)) = (run(false), run(true)) else {
            continue;
        };
        // The expert acts on the state, which repainting leaves alone.
        assert_eq!(plain.task, painted.task);
        assert_eq!(plain.samples.len(), painted.samples.len());
        let (a, b) = (&plain.samples[0], &painted.samples[0]);
        assert_eq!(a.action, b.action);
        assert_eq!(a.target, b.target);
        let frame = |s: &Sample| crate::features::frame(&s.obs, (64, 64)).unwrap();
        let (fa, fb) = (frame(a), frame(b));
        changed += (fa.rgb != fb.rgb) as usize;
        // The named block keeps its colour: its pixel at the keypoint target is the same.
        let t = a.target.unwrap();
        let at = |p: f32| (((p + 1.0) * 32.0) as usize).min(63);
        let i = 3 * (at(t[1]) * 64 + at(t[0]));
        assert_eq!(fa.rgb[i..i + 3], fb.rgb[i..i + 3], "seed {seed}");
    }
    assert!(changed >= 6, "{changed} of 12 scenes repainted");
}
