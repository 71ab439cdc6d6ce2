//! Demonstrations for the learned skills: the scripted experts in random scenes, each
//! tick's observation and action, with a paraphrase of the skill text.
//!
//! Held out of every training scene: purple blocks and orange bowls (purple appears only
//! as a bowl, orange only as a block), so the generalisation tests see colour words the
//! policy never saw in that role.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sayzen_schemas::{vocab, Action, Header, Observation, SceneSpec};
use sayzen_sim::experts::{bowl_spot, free_spot, Expert, Step, Task};
use sayzen_sim::predicates::ZONES;
use sayzen_sim::scene::COLORS;
use sayzen_sim::{SimConfig, World};
use serde::Deserialize;

pub(crate) mod crowd;

/// The frozen phrasings (`skills/data/paraphrases.json`).
pub const PARAPHRASES: &str = include_str!("../data/paraphrases.json");

/// Which colours a scene may use, and how its objects stand.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colours {
    /// Training colours: no purple block, no orange bowl.
    Training,
    /// Held out: every scene has a purple block or an orange bowl, and the task uses it.
    HeldOut,
    /// Training colours, and the task's object has one of its own colour beside it: a
    /// block with a bowl of its colour next to it, which a pick picks, or in which a
    /// place puts another block ([`beside_pair`]).
    Distractor,
    /// Training colours, and the target crowded as earlier steps of a plan leave it: a
    /// place's bowl already holding blocks or its block standing on another, a pick's
    /// block in a bowl or on another block ([`crowd`]).
    Crowded,
}

impl Colours {
    /// The scenes named `training`, `held-out`, `distractor` or `crowded` (the examples'
    /// arguments).
    pub fn parse(name: &str) -> Option<Colours> {
        match name {
            "training" => Some(Colours::Training),
            "held-out" => Some(Colours::HeldOut),
            "distractor" => Some(Colours::Distractor),
            "crowded" => Some(Colours::Crowded),
            _ => None,
        }
    }
}

/// Whether `name` is an object in its held-out role (a purple block, an orange bowl): no
/// training text may name one, not even as an object that is absent, or the held-out
/// measurements would test a word the networks were taught to reject.
pub fn held_out_role(name: &str) -> bool {
    name == "purple block" || name == "orange bowl"
}

/// The skill a sample teaches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Skill {
    /// `pick up the X`.
    Pick,
    /// `place it in / on / at …`.
    Place,
}

impl Skill {
    /// The learned skills, in the vocabulary's order ([`vocab::SKILLS`]).
    pub const ALL: [Skill; 2] = [Skill::Pick, Skill::Place];

    /// The skill's name on the bus.
    pub fn name(self) -> &'static str {
        vocab::SKILLS[Skill::ALL.iter().position(|s| *s == self).unwrap_or(0)]
    }

    /// The skill named `name` on the bus.
    pub fn from_name(name: &str) -> Option<Skill> {
        let i = vocab::SKILLS.iter().position(|s| *s == name)?;
        Skill::ALL.get(i).copied()
    }

    /// The skill that carries out `task`.
    pub fn of(task: &Task) -> Skill {
        Skill::from_name(task.skill()).unwrap_or(Skill::Pick)
    }
}

#[derive(Deserialize)]
struct Phrasings {
    pick: Vec<String>,
    place_in: Vec<String>,
    place_on: Vec<String>,
    place_at: Vec<String>,
    place_middle: Vec<String>,
}

/// Paraphrases of skill texts.
pub struct Paraphraser {
    p: Phrasings,
}

impl Paraphraser {
    /// The frozen phrasings.
    pub fn new() -> Paraphraser {
        Paraphraser {
            // A file compiled into the binary and checked by a test.
            p: serde_json::from_str(PARAPHRASES).unwrap_or(Phrasings {
                pick: vec!["pick up the {x}".into()],
                place_in: vec!["place it in the {x}".into()],
                place_on: vec!["place it on the {x}".into()],
                place_at: vec!["place it on the {zone} side".into()],
                place_middle: vec!["place it in the middle".into()],
            }),
        }
    }

    /// Every phrasing of `task` (the canonical skill text first).
    pub fn all(&self, task: &Task) -> Vec<String> {
        let fill = |ts: &[String], x: &str| -> Vec<String> {
            let mut out = Vec::new();
            for t in ts {
                out.push(t.replace("{x}", x));
                if x.ends_with(" block") {
                    out.push(t.replace("{x}", &x.replace(" block", " cube")));
                }
            }
            out
        };
        match task {
            Task::Pick(x) => fill(&self.p.pick, x),
            Task::PlaceIn(y) => fill(&self.p.place_in, y),
            Task::PlaceOn(y) => fill(&self.p.place_on, y),
            Task::PlaceAt(sayzen_sim::Zone::Middle) => self.p.place_middle.clone(),
            Task::PlaceAt(z) => self
                .p
                .place_at
                .iter()
                .map(|t| t.replace("{zone}", z.side()))
                .collect(),
        }
    }

    /// One phrasing of `task`, drawn by `rng`; the canonical text half of the time.
    pub fn draw(&self, task: &Task, rng: &mut impl Rng) -> String {
        let all = self.all(task);
        if rng.gen_bool(0.5) || all.len() == 1 {
            task.text()
        } else {
            all[rng.gen_range(1..all.len())].clone()
        }
    }
}

impl Default for Paraphraser {
    fn default() -> Self {
        Paraphraser::new()
    }
}

/// A scene for episode `seed` under `colours`: 2 to 4 blocks, 1 or 2 bowls, distinct
/// colours per kind (a crowded episode's scene is the training scene; [`start`] crowds
/// it).
pub fn scene(seed: u64, colours: Colours) -> SceneSpec {
    if colours == Colours::Distractor {
        return distractor_scene(seed);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0da7_a5e7);
    let all: Vec<&str> = COLORS.iter().map(|c| c.0).collect();
    let mut block_colours: Vec<&str> = all.iter().copied().filter(|c| *c != "purple").collect();
    let mut bowl_colours: Vec<&str> = all.iter().copied().filter(|c| *c != "orange").collect();
    block_colours.shuffle(&mut rng);
    bowl_colours.shuffle(&mut rng);
    let blocks = rng.gen_range(2..=4);
    let bowls = rng.gen_range(1..=2);
    let mut objects: Vec<String> = block_colours[..blocks]
        .iter()
        .map(|c| format!("{c} block"))
        .collect();
    objects.extend(bowl_colours[..bowls].iter().map(|c| format!("{c} bowl")));
    if colours == Colours::HeldOut {
        // Swap one block for purple, or one bowl for orange (each half the time).
        if rng.gen_bool(0.5) {
            objects[0] = "purple block".into();
        } else {
            objects[blocks] = "orange bowl".into();
        }
    }
    SceneSpec {
        objects,
        seed,
        poses: None,
    }
}

/// The training scene of `seed` with a block and a bowl of its colour side by side: the
/// pair first in the object list (block, bowl), both pinned, 0.5 to 3 cm apart at the
/// rims; the bowl of that colour takes the first bowl's place when the scene lacked it.
fn distractor_scene(seed: u64) -> SceneSpec {
    use sayzen_schemas::ObjectKind;
    use sayzen_sim::scene::{footprint, WORK_HALF};
    let base = scene(seed, Colours::Training);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd157_a7c7);
    let blocks: Vec<String> = sayzen_sim::scene::blocks(&base)
        .into_iter()
        .cloned()
        .collect();
    let bowls: Vec<String> = sayzen_sim::scene::bowls(&base)
        .into_iter()
        .cloned()
        .collect();
    // A block whose colour a training bowl may have (orange bowls are held out); at most
    // one of the two or more blocks is orange.
    let able: Vec<&String> = blocks.iter().filter(|b| !b.starts_with("orange")).collect();
    let block = able[rng.gen_range(0..able.len())].clone();
    let bowl = block.replace(" block", " bowl");
    let mut rest_bowls: Vec<String> = bowls.iter().filter(|b| **b != bowl).cloned().collect();
    if rest_bowls.len() == bowls.len() {
        rest_bowls.remove(0);
    }
    let mut objects = vec![block.clone(), bowl.clone()];
    objects.extend(blocks.iter().filter(|b| **b != block).cloned());
    objects.extend(rest_bowls);
    let (rb, rw) = (footprint(ObjectKind::Block), footprint(ObjectKind::Bowl));
    let mut pair = ([0.0, 0.0], [0.0, 0.2]);
    for _ in 0..200 {
        let lim = WORK_HALF - rb;
        let (x, y) = (rng.gen_range(-lim..lim), rng.gen_range(-lim..lim));
        let a = rng.gen_range(0.0..std::f64::consts::TAU);
        let d = rb + rw + rng.gen_range(0.005..0.03);
        let (bx, by) = (x + d * a.cos(), y + d * a.sin());
        if bx.abs() <= WORK_HALF - rw && by.abs() <= WORK_HALF - rw {
            pair = ([x, y], [bx, by]);
            break;
        }
    }
    SceneSpec {
        objects,
        seed,
        poses: Some([(block, pair.0), (bowl, pair.1)].into_iter().collect()),
    }
}

/// The block and the bowl of its colour that stand side by side in a
/// [`Colours::Distractor`] scene (its first two objects, both pinned); `None` otherwise.
pub fn beside_pair(scene: &SceneSpec) -> Option<(&String, &String)> {
    let (a, b) = (scene.objects.first()?, scene.objects.get(1)?);
    let poses = scene.poses.as_ref()?;
    let same = a
        .strip_suffix(" block")
        .is_some_and(|c| Some(c) == b.strip_suffix(" bowl"));
    (same && poses.contains_key(a) && poses.contains_key(b)).then_some((a, b))
}

/// One tick of a demonstration.
#[derive(Clone, Debug)]
pub struct Sample {
    /// What the policy sees.
    pub obs: Observation,
    /// The phrasing of the skill text the episode was given.
    pub text: String,
    /// What the expert did.
    pub action: Action,
    /// The expert judged the task done at this observation (the action is a no-op).
    pub terminate: bool,
    /// Where the task's object appears in the image, (x, y) in [-1, 1]: privileged,
    /// for the auxiliary keypoint loss at training time only.
    pub target: Option<[f32; 2]>,
}

/// Where in the image the place `task` is about appears: a pick's block, a place's
/// bowl or block, and for a zone the free spot of it the expert puts the block on
/// ([`free_spot`], which the expert fixes on its first tick; nothing moves but the held
/// block, so it is the same spot every tick while it is held). The keypoint is then
/// "where the goal is" for every task, and a zone place learns it as a place does a
/// bowl.
pub fn target_in_image(world: &World, task: &Task) -> Option<[f32; 2]> {
    let [x, y] = match task {
        Task::Pick(name) | Task::PlaceIn(name) | Task::PlaceOn(name) => {
            let (_, pose) = world.objects().into_iter().find(|(o, _)| &o.name == name)?;
            let p = pose.translation.vector;
            match (task, crowded_bowl_spot(world, name)) {
                (Task::PlaceIn(_), Some([x, y])) => world.camera()?.project([x, y, p.z + 0.02])?,
                _ => world.camera()?.project([p.x, p.y, p.z + 0.02])?,
            }
        }
        Task::PlaceAt(zone) => {
            // Once the block is let go it would stand on the spot, and the next free one
            // differ: no target then (the retreat does not need one).
            let held = world.held()?.to_string();
            let state = world.state(Header::new("target"));
            let [x, y] = free_spot(&state, *zone, &held)?;
            world.camera()?.project([x, y, 0.02])?
        }
    };
    Some([x as f32, y as f32])
}

/// While a block is held, where the place expert puts it in `bowl` when the bowl
/// already holds blocks ([`bowl_spot`]: the free side, which is then the place's
/// keypoint, as a zone's free spot is); `None` for an empty bowl (its centre) or
/// nothing held.
fn crowded_bowl_spot(world: &World, bowl: &str) -> Option<[f64; 2]> {
    let held = world.held()?;
    let state = world.state(Header::new("target"));
    let b = state.objects.iter().find(|o| o.name == bowl)?;
    let spot = bowl_spot(&state, b, held);
    (spot != [b.pose.position[0], b.pose.position[1]]).then_some(spot)
}

/// A demonstration: one skill run by its expert.
#[derive(Clone, Debug)]
pub struct Episode {
    /// The skill.
    pub skill: Skill,
    /// The task in the skill's own words.
    pub task: Task,
    /// Its samples in order.
    pub samples: Vec<Sample>,
    /// The task's predicate held at the end.
    pub success: bool,
}

/// Draws the task of episode `seed`: a pick of a random block or, for places, the block
/// to hold and where to put it (preferring the held-out colour when `colours` asks; in a
/// distractor scene, the pair's block to pick or its bowl to place in).
pub fn task_of(scene: &SceneSpec, skill: Skill, rng: &mut impl Rng) -> (String, Task) {
    let blocks = sayzen_sim::scene::blocks(scene);
    let bowls = sayzen_sim::scene::bowls(scene);
    if let Some((block, bowl)) = beside_pair(scene) {
        // The pick's block has its bowl beside it; the place's bowl has its block.
        return match skill {
            Skill::Pick => (block.clone(), Task::Pick(block.clone())),
            Skill::Place => {
                let others: Vec<&&String> = blocks.iter().filter(|b| **b != block).collect();
                let x = (*others[rng.gen_range(0..others.len())]).clone();
                (x, Task::PlaceIn(bowl.clone()))
            }
        };
    }
    let held_out = |o: &&&String| o.starts_with("purple") || o.starts_with("orange");
    let x = blocks
        .iter()
        .find(held_out)
        .copied()
        .unwrap_or(blocks[rng.gen_range(0..blocks.len())])
        .clone();
    match skill {
        Skill::Pick => (x.clone(), Task::Pick(x)),
        Skill::Place => {
            let others: Vec<&&String> = blocks.iter().filter(|b| ***b != x).collect();
            let task = match bowls.iter().find(held_out) {
                Some(b) => Task::PlaceIn((*b).clone()),
                None => match rng.gen_range(0..4) {
                    0 | 1 => Task::PlaceIn(bowls[rng.gen_range(0..bowls.len())].clone()),
                    2 => Task::PlaceOn((*others[rng.gen_range(0..others.len())]).clone()),
                    _ => Task::PlaceAt(ZONES[rng.gen_range(0..ZONES.len())]),
                },
            };
            (x, task)
        }
    }
}

/// The start of episode `seed` of `skill` in scenes of `colours`: the world, the block
/// the task is about, and the task (drawn with `rng`, which the caller goes on using).
/// A crowded episode is arranged by the experts first; a place starts from the
/// expert's pick of its block. `None` when the scene cannot be built or an expert's
/// move fails.
pub fn start(
    cfg: &SimConfig,
    seed: u64,
    skill: Skill,
    colours: Colours,
    rng: &mut impl Rng,
) -> Option<(World, String, Task)> {
    let scene = scene(seed, colours);
    let (x, task) = match colours {
        Colours::Crowded => crowd::task(&scene, skill, rng),
        _ => task_of(&scene, skill, rng),
    };
    let mut world = World::new(cfg.clone(), &scene).ok()?;
    if colours == Colours::Crowded {
        crowd::arrange(&mut world, &x, &task, rng)?;
    }
    if skill == Skill::Place {
        sayzen_sim::experts::run(&mut world, &mut Expert::new(Task::Pick(x.clone())));
        if world.held() != Some(x.as_str()) {
            return None;
        }
    }
    Some((world, x, task))
}

/// How a demonstration departs from the expert's own run in its own scene.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Variation {
    /// With `noise` > 0, each executed step is perturbed by up to that fraction of the
    /// largest step (the recorded label stays the expert's own action).
    pub noise: f64,
    /// Each object the task does not name (nor the block a place holds) is painted, one
    /// in two, in a colour that is none of the named ones ([`unnamed_colour`]).
    pub repaint: bool,
}

/// How far (RGB, Euclidean, each channel in [0, 1]) an [`unnamed_colour`] stays from
/// every named colour and from the table's: about the distance of orange from yellow.
pub const UNNAMED_DISTANCE: f32 = 0.3;

/// A colour no word names: drawn in the RGB cube until it is [`UNNAMED_DISTANCE`] from
/// every colour of [`COLORS`] (so never near orange or purple either, whose roles are
/// held out) and from the table's.
pub fn unnamed_colour(rng: &mut impl Rng) -> [f32; 3] {
    const TABLE: [f32; 3] = [0.78, 0.64, 0.46];
    loop {
        let c: [f32; 3] = [rng.gen(), rng.gen(), rng.gen()];
        let far = |n: &[f32; 3]| {
            let d2: f32 = c.iter().zip(n).map(|(a, b)| (a - b) * (a - b)).sum();
            d2 >= UNNAMED_DISTANCE * UNNAMED_DISTANCE
        };
        if far(&TABLE) && COLORS.iter().all(|(_, n)| far(n)) {
            return c;
        }
    }
}

/// Paints, one in two, the objects of `world` that are neither named by `task` nor
/// `held` in an [`unnamed_colour`] (its own random stream, from `seed`).
fn repaint_unnamed(world: &mut World, task: &Task, held: &str, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5e9a_1a7e_c010_0125);
    let named = task.object();
    let names: Vec<String> = world.objects().into_iter().map(|(o, _)| o.name).collect();
    for name in names {
        if Some(name.as_str()) == named || name == held {
            continue;
        }
        if rng.gen_bool(0.5) {
            world.repaint(&name, unnamed_colour(&mut rng));
        }
    }
}

/// Records the expert doing `skill` in episode `seed`. For places, the pick that comes
/// first runs unrecorded. `max_ticks` bounds each run; `var` says how the run departs
/// from the expert's own ([`Variation`]).
pub fn demonstrate(
    cfg: &SimConfig,
    seed: u64,
    skill: Skill,
    colours: Colours,
    phrases: &Paraphraser,
    max_ticks: u32,
    var: Variation,
) -> Option<Episode> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let (mut world, x, task) = start(cfg, seed, skill, colours, &mut rng)?;
    if var.repaint {
        repaint_unnamed(&mut world, &task, &x, seed);
    }
    let noise = var.noise;
    let text = phrases.draw(&task, &mut rng);
    // Start from a wandered-off arm in three episodes of four: from the same home pose
    // every time, the tool's position a few ticks in already says where the expert is
    // heading, and a policy learns to continue its own motion instead of looking.
    if rng.gen_bool(0.75) {
        let hold = world.held().is_some();
        for _ in 0..rng.gen_range(1..=8) {
            world.step(&Action {
                dx: rng.gen_range(-0.05..0.05),
                dy: rng.gen_range(-0.05..0.05),
                dz: rng.gen_range(-0.02..0.04),
                suction: hold,
                ..Default::default()
            });
        }
    }
    let mut expert = Expert::new(task.clone());
    let mut samples = Vec::new();
    let mut suction = world.held().is_some();
    for _ in 0..max_ticks {
        let obs = world.observe(Header::new("data"));
        let target = target_in_image(&world, &task);
        match expert.act(&world.state(Header::new("data"))) {
            Step::Act(a) => {
                suction = a.suction;
                // DART-style: the label is the expert's action; what runs may be
                // perturbed, so the data visits states off the expert's own path.
                let mut run = a.clone();
                if noise > 0.0 {
                    let mut jitter = |v: &mut f64, max: f64| {
                        *v += noise * max * (rng.gen::<f64>() * 2.0 - 1.0);
                    };
                    jitter(&mut run.dx, 0.05);
                    jitter(&mut run.dy, 0.05);
                    jitter(&mut run.dz, 0.05);
                    jitter(&mut run.dyaw, 0.4);
                }
                world.step(&run);
                samples.push(Sample {
                    obs,
                    text: text.clone(),
                    action: a,
                    terminate: false,
                    target,
                });
            }
            Step::Done => {
                samples.push(Sample {
                    obs,
                    text: text.clone(),
                    action: Action {
                        suction,
                        ..Default::default()
                    },
                    terminate: true,
                    target,
                });
                break;
            }
            Step::Failed(_) => return None,
        }
    }
    let success = task.goal(&x).holds(&world.state(Header::new("data")));
    Some(Episode {
        skill,
        task,
        samples,
        success,
    })
}

#[cfg(test)]
mod tests;
