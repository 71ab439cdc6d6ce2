//! Scripted experts that use privileged world state: "pick up the X", "place it in / on Y",
//! "place it on the SIDE side". They are the teachers of the learned skills, and a
//! stand-in skill until those exist.

use nalgebra::Vector3;
use sayzen_schemas::{Action, Header, ObjectKind, WorldState};

use crate::convert::msg_to_pose;
use crate::predicates::Zone;
use crate::scene::{BLOCK_HALF, BOWL_BASE, BOWL_RADIUS, WORK_HALF};
use crate::{SimConfig, World};

mod bowl;
mod report;
use bowl::bowl_floor;
pub use bowl::bowl_spot;
pub use report::{evaluate, random_scene, ExpertReport};

/// Height the cup travels at between objects.
const TRAVEL_Z: f64 = 0.15;
/// How close above its target (in x, y) the tool must be before an expert descends; the
/// descent itself keeps steering to the exact spot.
const APPROACH_TOLERANCE: f64 = 0.012;
/// How far from a block's centre (x, y) the suction cup still holds it.
const CUP_HOLD: f64 = 0.017;
/// Tick budget of one expert run.
pub const TICK_BUDGET: u32 = 150;

pub use sayzen_schemas::vocab::{templates, Task};

/// Whether the scripted expert could carry out skill text `text` in `state`: a pick of
/// a block with nothing held and nothing stacked on it, a place into a bowl, onto another
/// block or into a zone while holding one. (The learned value networks replace this.)
pub fn feasible(text: &str, state: &WorldState) -> bool {
    let Some(task) = Task::parse(text) else {
        return false;
    };
    let find = |n: &str| state.objects.iter().find(|o| o.name == n);
    match (&task, &state.held) {
        (Task::Pick(x), None) => match find(x) {
            Some(o) if o.kind == ObjectKind::Block => !state.objects.iter().any(|b| {
                b.name != o.name
                    && b.kind == ObjectKind::Block
                    && (b.pose.position[0] - o.pose.position[0])
                        .hypot(b.pose.position[1] - o.pose.position[1])
                        < 0.04
                    && b.pose.position[2] > o.pose.position[2] + 0.02
            }),
            _ => false,
        },
        (Task::PlaceIn(y), Some(_)) => find(y).is_some_and(|o| o.kind == ObjectKind::Bowl),
        (Task::PlaceOn(y), Some(h)) => {
            y != h && find(y).is_some_and(|o| o.kind == ObjectKind::Block)
        }
        (Task::PlaceAt(_), Some(_)) => true,
        _ => false,
    }
}

/// What the expert does this tick.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// Send this action.
    Act(Action),
    /// The task is done (by the expert's own reading of the state).
    Done,
    /// The task cannot be done, and why.
    Failed(Failure),
}

/// Why an expert gave a task up.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Failure {
    /// It ran out of ticks.
    #[error("no success within {0} ticks")]
    OutOfTicks(u32),
    /// The task names an object the table lacks.
    #[error("there is no {0} on the table")]
    Absent(String),
    /// The pick names something that is not a block.
    #[error("the {0} cannot be picked up")]
    NotPickable(String),
    /// A pick while a block is held.
    #[error("already holding the {0}")]
    AlreadyHolding(String),
    /// A pick of a covered block.
    #[error("something is on top of the {0}")]
    Covered(String),
    /// The cup did not take hold.
    #[error("could not get a grip on the {0}")]
    NoGrip(String),
    /// A place with nothing held.
    #[error("nothing is held")]
    NothingHeld,
    /// A place into something that is not a bowl.
    #[error("the {0} is not a bowl")]
    NotABowl(String),
    /// A place of the held block onto itself.
    #[error("cannot place the {0} on itself")]
    OnItself(String),
    /// A zone without room.
    #[error("no free place at the {0} side")]
    NoFreePlace(&'static str),
    /// A pick task given to the place.
    #[error("not a place task")]
    NotAPlace,
    /// The held block fell before its place.
    #[error("the {0} was dropped")]
    Dropped(String),
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Rise,
    Approach,
    Descend,
    Lift,
    Release(u32),
    Retreat,
}

/// A scripted expert running one task.
#[derive(Clone, Debug)]
pub struct Expert {
    task: Task,
    phase: Phase,
    ticks: u32,
    retries: u32,
    /// Where a place goes, fixed once chosen (in a bowl: from the bowl's centre).
    spot: Option<[f64; 2]>,
    /// The block being placed, fixed at the start.
    held: Option<String>,
    /// Cup height at which a place lets go, fixed at the start.
    release_z: Option<f64>,
    max_step: f64,
}

fn toward(from: &Vector3<f64>, to: &Vector3<f64>, max: f64) -> [f64; 3] {
    let d = to - from;
    [
        d.x.clamp(-max, max),
        d.y.clamp(-max, max),
        d.z.clamp(-max, max),
    ]
}

fn action(d: [f64; 3], suction: bool) -> Step {
    Step::Act(Action {
        header: Header::new("expert"),
        dx: d[0],
        dy: d[1],
        dz: d[2],
        dyaw: 0.0,
        suction,
    })
}

fn position(state: &WorldState, name: &str) -> Option<Vector3<f64>> {
    state
        .objects
        .iter()
        .find(|o| o.name == name)
        .map(|o| Vector3::from(o.pose.position))
}

/// How far above its release height a place lets go (the held block's bottom then 8 to
/// 16 mm above where it comes to rest). The expert's own descent lands on the release
/// height (its clean runs release on the same ticks with 2 mm as with 8); what the band
/// changes is the perturbed demonstrations, whose releases then spread over it.
pub const RELEASE_BAND: f64 = 0.008;

/// A free point of the zone: on a grid, nearest the zone's centre first, clear of blocks
/// (other than `held`) and bowls.
pub fn free_spot(state: &WorldState, zone: Zone, held: &str) -> Option<[f64; 2]> {
    let [cx, cy] = zone.centre();
    let lim = WORK_HALF - 0.03;
    let mut cands = Vec::new();
    for i in -8..=8 {
        for j in -8..=8 {
            let (x, y) = (cx + i as f64 * 0.025, cy + j as f64 * 0.025);
            if x.abs() <= lim && y.abs() <= lim && zone.contains(x, y) {
                cands.push([x, y]);
            }
        }
    }
    cands.sort_by(|a, b| {
        let da = (a[0] - cx).powi(2) + (a[1] - cy).powi(2);
        let db = (b[0] - cx).powi(2) + (b[1] - cy).powi(2);
        da.total_cmp(&db)
    });
    cands.into_iter().find(|p| {
        state.objects.iter().filter(|o| o.name != held).all(|o| {
            let d =
                ((o.pose.position[0] - p[0]).powi(2) + (o.pose.position[1] - p[1]).powi(2)).sqrt();
            match o.kind {
                ObjectKind::Block => d > 0.065,
                ObjectKind::Bowl => d > BOWL_RADIUS + 0.04,
            }
        })
    })
}

impl Expert {
    /// An expert for `task` with the sim's default step limit.
    pub fn new(task: Task) -> Expert {
        Expert {
            task,
            phase: Phase::Rise,
            ticks: 0,
            retries: 0,
            spot: None,
            held: None,
            release_z: None,
            max_step: SimConfig::default().max_step[0],
        }
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// Phase name, for progress reports.
    pub fn phase(&self) -> &'static str {
        match self.phase {
            Phase::Rise => "rise",
            Phase::Approach => "approach",
            Phase::Descend => "descend",
            Phase::Lift => "lift",
            Phase::Release(_) => "release",
            Phase::Retreat => "retreat",
        }
    }

    /// The next step as a decision on `state` alone, for labelling states a learned
    /// policy reached (DAgger). A pick's phases are read off the state instead of this
    /// expert's history: its descent is committed once begun, so a policy state beside
    /// the block at half height was labelled "descend" in one history and "rise and
    /// centre" in another, and a network taught both hovered (docs/SKILLS.md, fifteenth
    /// session). Here: holding the block, lift; within the cup's hold of the block's
    /// centre (17 mm) above its top face, descend; low and off to the side, rise;
    /// otherwise approach. A place keeps its phases (its descent only corrects sideways).
    pub fn act_on_state(&mut self, state: &WorldState) -> Step {
        if let Task::Pick(x) = &self.task {
            if let Some(p) = position(state, x) {
                let tip = Vector3::from(msg_to_pose(&state.ee_pose).translation.vector);
                let top = p.z + BLOCK_HALF;
                let off = (tip.xy() - p.xy()).norm();
                self.retries = 0;
                self.phase = if state.held.as_deref() == Some(x.as_str()) {
                    Phase::Lift
                } else if off < CUP_HOLD && tip.z >= top - 0.005 && tip.z < top + 0.11 {
                    Phase::Descend
                } else if off >= 0.01 && tip.z < top + 0.06 {
                    Phase::Rise
                } else {
                    Phase::Approach
                };
            }
        }
        self.act(state)
    }

    /// The next step given the current world state.
    pub fn act(&mut self, state: &WorldState) -> Step {
        self.ticks += 1;
        if self.ticks > TICK_BUDGET {
            return Step::Failed(Failure::OutOfTicks(TICK_BUDGET));
        }
        let tip = Vector3::from(msg_to_pose(&state.ee_pose).translation.vector);
        match self.task.clone() {
            Task::Pick(x) => self.pick(state, &x, tip),
            task => self.place(state, &task, tip),
        }
    }

    fn pick(&mut self, state: &WorldState, x: &str, tip: Vector3<f64>) -> Step {
        let Some(obj) = state.objects.iter().find(|o| o.name == x) else {
            return Step::Failed(Failure::Absent(x.to_string()));
        };
        if obj.kind != ObjectKind::Block {
            return Step::Failed(Failure::NotPickable(x.to_string()));
        }
        match (&state.held, self.phase) {
            (Some(h), Phase::Lift) if h == x => {}
            (Some(h), _) if h == x => self.phase = Phase::Lift,
            (Some(h), _) => return Step::Failed(Failure::AlreadyHolding(h.clone())),
            (None, Phase::Lift) => self.phase = Phase::Rise,
            _ => {}
        }
        let p = Vector3::from(obj.pose.position);
        let top = p.z + BLOCK_HALF;
        // Something resting on the block hides its top face.
        if state.objects.iter().any(|o| {
            o.name != x
                && o.kind == ObjectKind::Block
                && (o.pose.position[0] - p.x).hypot(o.pose.position[1] - p.y) < 2.0 * BLOCK_HALF
                && o.pose.position[2] > p.z + BLOCK_HALF
        }) {
            return Step::Failed(Failure::Covered(x.to_string()));
        }
        let above = Vector3::new(p.x, p.y, top + 0.08);
        loop {
            match self.phase {
                Phase::Rise => {
                    if tip.z >= top + 0.06 || (tip.xy() - p.xy()).norm() < 0.01 {
                        self.phase = Phase::Approach;
                        continue;
                    }
                    return action(
                        toward(&tip, &Vector3::new(tip.x, tip.y, top + 0.08), self.max_step),
                        false,
                    );
                }
                Phase::Approach => {
                    // Descend once within 12 mm (the cup holds within 17 mm of the face's
                    // centre, and the descent keeps correcting): a threshold a learned
                    // policy, seeing 3-pixel blocks, can imitate.
                    if (tip.xy() - p.xy()).norm() < APPROACH_TOLERANCE
                        && (tip.z - above.z).abs() < 0.03
                    {
                        self.phase = Phase::Descend;
                        continue;
                    }
                    let mut goal = above;
                    goal.z = goal.z.max(tip.z.min(TRAVEL_Z));
                    if (tip.xy() - p.xy()).norm() < 0.02 {
                        goal.z = above.z;
                    }
                    return action(toward(&tip, &goal, self.max_step), false);
                }
                Phase::Descend => {
                    if tip.z < top - 0.005 {
                        // Pressed past the face without a grip: back off and retry.
                        self.retries += 1;
                        if self.retries > 2 {
                            return Step::Failed(Failure::NoGrip(x.to_string()));
                        }
                        self.phase = Phase::Approach;
                        return action([0.0, 0.0, 0.03], false);
                    }
                    let goal = Vector3::new(p.x, p.y, top - 0.002);
                    let step = if tip.z - top < 0.03 {
                        0.01
                    } else {
                        self.max_step
                    };
                    return action(toward(&tip, &goal, step), true);
                }
                Phase::Lift => {
                    if tip.z >= TRAVEL_Z - 0.02 {
                        return Step::Done;
                    }
                    return action(
                        toward(&tip, &Vector3::new(tip.x, tip.y, TRAVEL_Z), self.max_step),
                        true,
                    );
                }
                Phase::Release(_) | Phase::Retreat => {
                    self.phase = Phase::Rise;
                }
            }
        }
    }

    /// Where a place goes (x, y) and the height the held block's bottom must come to.
    fn place_target(
        &mut self,
        state: &WorldState,
        task: &Task,
        held: &str,
    ) -> Result<([f64; 2], f64), Failure> {
        Ok(match task {
            Task::PlaceIn(y) => match state.objects.iter().find(|o| &o.name == y) {
                Some(o) if o.kind == ObjectKind::Bowl => {
                    // Kept relative to the bowl, chosen once.
                    let [bx, by, _] = o.pose.position;
                    let [dx, dy] = *self.spot.get_or_insert_with(|| {
                        let [x, y] = bowl_spot(state, o, held);
                        [x - bx, y - by]
                    });
                    let spot = [bx + dx, by + dy];
                    (spot, bowl_floor(state, spot, held))
                }
                Some(_) => return Err(Failure::NotABowl(y.clone())),
                None => return Err(Failure::Absent(y.clone())),
            },
            Task::PlaceOn(y) => {
                if y == held {
                    return Err(Failure::OnItself(y.clone()));
                }
                match state.objects.iter().find(|o| &o.name == y) {
                    Some(o) if o.kind == ObjectKind::Block => (
                        [o.pose.position[0], o.pose.position[1]],
                        o.pose.position[2] + BLOCK_HALF,
                    ),
                    Some(o) => ([o.pose.position[0], o.pose.position[1]], BOWL_BASE),
                    None => return Err(Failure::Absent(y.clone())),
                }
            }
            Task::PlaceAt(z) => {
                if self.spot.is_none() {
                    self.spot = free_spot(state, *z, held);
                }
                match self.spot {
                    Some(s) => (s, 0.0),
                    None => return Err(Failure::NoFreePlace(z.name())),
                }
            }
            Task::Pick(_) => return Err(Failure::NotAPlace),
        })
    }

    fn place(&mut self, state: &WorldState, task: &Task, tip: Vector3<f64>) -> Step {
        let held = match (&self.held, &state.held) {
            (None, Some(h)) => {
                self.held = Some(h.clone());
                h.clone()
            }
            (Some(h), _) => h.clone(),
            (None, None) => return Step::Failed(Failure::NothingHeld),
        };
        // Where to put it, and how high the held block's bottom must come to.
        let (spot, floor) = match self.place_target(state, task, &held) {
            Ok(t) => t,
            Err(why) => return Step::Failed(why),
        };
        let held_now = state.held.as_deref() == Some(held.as_str());
        let release_tip_z = *self.release_z.get_or_insert_with(|| {
            let obj_bottom =
                position(state, &held).map_or(tip.z - 2.0 * BLOCK_HALF, |p| p.z - BLOCK_HALF);
            floor + 0.008 + (tip.z - obj_bottom).max(0.0)
        });
        let target = Vector3::new(spot[0], spot[1], TRAVEL_Z);
        loop {
            match self.phase {
                Phase::Rise => {
                    if !held_now {
                        return Step::Failed(Failure::Dropped(held.clone()));
                    }
                    if tip.z >= TRAVEL_Z - 0.02 || (tip.xy() - target.xy()).norm() < 0.005 {
                        self.phase = Phase::Approach;
                        continue;
                    }
                    return action(
                        toward(&tip, &Vector3::new(tip.x, tip.y, TRAVEL_Z), self.max_step),
                        true,
                    );
                }
                Phase::Approach => {
                    if !held_now {
                        return Step::Failed(Failure::Dropped(held.clone()));
                    }
                    if (tip.xy() - target.xy()).norm() < APPROACH_TOLERANCE {
                        self.phase = Phase::Descend;
                        continue;
                    }
                    let mut goal = target;
                    goal.z = tip.z.max(release_tip_z);
                    return action(toward(&tip, &goal, self.max_step), true);
                }
                Phase::Descend => {
                    if !held_now {
                        return Step::Failed(Failure::Dropped(held.clone()));
                    }
                    // Let go within RELEASE_BAND of the release height: a learned place
                    // that stops a few millimetres above it (measured: stacks ending
                    // aligned at 0–3 mm above a 2 mm band, holding) has seen releases
                    // there.
                    if tip.z <= release_tip_z + RELEASE_BAND {
                        self.phase = Phase::Release(0);
                        continue;
                    }
                    let goal = Vector3::new(spot[0], spot[1], release_tip_z);
                    let step = if tip.z - release_tip_z < 0.03 {
                        0.01
                    } else {
                        self.max_step
                    };
                    return action(toward(&tip, &goal, step), true);
                }
                Phase::Release(n) => {
                    if n >= 3 {
                        self.phase = Phase::Retreat;
                        continue;
                    }
                    self.phase = Phase::Release(n + 1);
                    return action([0.0; 3], false);
                }
                Phase::Retreat => {
                    if tip.z >= release_tip_z + 0.06 {
                        return Step::Done;
                    }
                    return action([0.0, 0.0, self.max_step], false);
                }
                Phase::Lift => self.phase = Phase::Rise,
            }
        }
    }
}

/// Runs an expert on a world until it is done, fails, or runs out of ticks; then lets the
/// world settle for a few ticks. Returns the number of ticks and the failure, if any.
pub fn run(world: &mut World, expert: &mut Expert) -> (u32, Option<Failure>) {
    let mut ticks = 0;
    let mut suction = world.held().is_some();
    loop {
        let state = world.state(Header::new("expert"));
        match expert.act(&state) {
            Step::Act(a) => {
                suction = a.suction;
                world.step(&a);
                ticks += 1;
            }
            Step::Done => break,
            Step::Failed(why) => return (ticks, Some(why)),
        }
    }
    for _ in 0..5 {
        world.step(&Action {
            suction,
            ..Default::default()
        });
    }
    (ticks, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// DAgger's labeller must itself succeed, also from where a policy strays: 40
    /// picks, half of them started low beside the block, each step decided on the state
    /// alone.
    #[test]
    fn an_expert_deciding_on_the_state_alone_picks_from_anywhere() {
        let mut ok = 0;
        for e in 0..40u64 {
            let scene = random_scene(e);
            let x = crate::scene::blocks(&scene)[0].clone();
            let mut world = World::new(SimConfig::without_camera(), &scene).unwrap();
            if e % 2 == 1 {
                // Down to the block's top height, 3–5 cm beside it.
                let st = world.state(Header::new("t"));
                let p = st
                    .objects
                    .iter()
                    .find(|o| o.name == x)
                    .unwrap()
                    .pose
                    .position;
                let tip = world.state(Header::new("t")).ee_pose.position;
                let goal = [p[0] + 0.03 + 0.002 * (e % 10) as f64, p[1], 0.045];
                for _ in 0..12 {
                    let tip_now = world.state(Header::new("t")).ee_pose.position;
                    let d = [0, 1, 2].map(|k| (goal[k] - tip_now[k]).clamp(-0.05, 0.05));
                    world.step(&Action {
                        dx: d[0],
                        dy: d[1],
                        dz: d[2],
                        ..Default::default()
                    });
                }
                assert!(tip[2] > 0.1);
            }
            let task = Task::Pick(x.clone());
            let mut expert = Expert::new(task.clone());
            let mut done = false;
            for _ in 0..80 {
                match expert.act_on_state(&world.state(Header::new("t"))) {
                    Step::Act(a) => world.step(&a),
                    Step::Done => {
                        done = true;
                        break;
                    }
                    Step::Failed(_) => break,
                }
            }
            ok += (done && task.goal(&x).holds(&world.state(Header::new("t")))) as u32;
        }
        assert!(ok >= 38, "{ok}/40 picks");
    }

    #[test]
    fn skill_texts_parse_back() {
        for t in [
            Task::Pick("red block".into()),
            Task::PlaceIn("green bowl".into()),
            Task::PlaceOn("blue block".into()),
            Task::PlaceAt(Zone::Left),
            Task::PlaceAt(Zone::Middle),
        ] {
            assert_eq!(Task::parse(&t.text()), Some(t));
        }
        assert_eq!(Task::parse("make coffee"), None);
    }
}
