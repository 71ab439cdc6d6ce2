//! The tabletop world: a plain struct around rapier's sets; [`World::step`] is the only way
//! time moves.

use ::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use sayzen_schemas::{
    Action, GripperState, Header, JointState, ObjectKind, ObjectState, Observation, SceneSpec,
    WorldState,
};
use sha2::{Digest, Sha256};

use crate::arm::{self, Joints, DOF};
use crate::camera::{Camera, Frame};
use crate::convert::{pose_to_glam, pose_to_msg, pose_to_na, vec_to_glam};
use crate::scene::{self, ObjectSpec, BLOCK_HALF, BOWL_BASE, BOWL_HEIGHT, BOWL_RADIUS, BOWL_WALL};
use crate::SimError;

/// Collision groups: the fixed environment, the objects, the arm's links, the cup.
const G_ENV: Group = Group::GROUP_1;
const G_OBJ: Group = Group::GROUP_2;
const G_ARM: Group = Group::GROUP_3;
const G_CUP: Group = Group::GROUP_4;

/// Where the arm's base stands: on the near edge of the table, facing +y.
pub const BASE_IN_WORLD: [f64; 3] = [0.0, -0.42, 0.0];
/// Cup pose the arm starts every episode in (world frame).
pub const HOME: [f64; 3] = [0.0, -0.10, 0.25];
/// Box the cup tip is clipped to (world frame): `[min, max]` per axis.
pub const WORKSPACE: [[f64; 2]; 3] = [[-0.32, 0.32], [-0.30, 0.32], [0.002, 0.45]];

/// Settings of the world: the vocabulary's [`SimSettings`](sayzen_schemas::vocab::SimSettings).
pub type SimConfig = sayzen_schemas::vocab::SimSettings;

#[derive(Clone, Debug)]
struct Object {
    spec: ObjectSpec,
    body: RigidBodyHandle,
}

#[derive(Clone, Copy, Debug)]
struct Held {
    object: usize,
    tool_from_object: Isometry3<f64>,
}

/// Segments of the arm drawn and ray-cast as capsules: `(from frame, to frame, radius)`.
const LINKS: [(usize, usize, f32); 7] = [
    (0, 1, 0.055),
    (1, 2, 0.05),
    (2, 3, 0.04),
    (3, 4, 0.035),
    (4, 5, 0.035),
    (5, 6, 0.032),
    (6, 7, arm::CUP_RADIUS as f32),
];

/// The simulated tabletop.
pub struct World {
    cfg: SimConfig,
    phys: PhysicsWorld,
    world_from_base: Isometry3<f64>,
    q: Joints,
    qd: Joints,
    links: Vec<RigidBodyHandle>,
    objects: Vec<Object>,
    suction: bool,
    held: Option<Held>,
    tick: u64,
    scene: SceneSpec,
    camera: Option<Camera>,
}

/// RGB packed into a collider's user data, for the camera.
pub(crate) fn pack_rgb(rgb: [f32; 3]) -> u128 {
    let c = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u128;
    (c(rgb[0]) << 16) | (c(rgb[1]) << 8) | c(rgb[2])
}

const TABLE_RGB: [f32; 3] = [0.78, 0.64, 0.46];
const ARM_RGB: [f32; 3] = [0.28, 0.29, 0.33];
const CUP_RGB: [f32; 3] = [0.08, 0.08, 0.08];

fn home_joints(world_from_base: &Isometry3<f64>) -> Joints {
    let target = world_from_base.inverse()
        * Isometry3::from_parts(
            Translation3::new(HOME[0], HOME[1], HOME[2]),
            arm::down_with_yaw(0.0),
        );
    arm::inverse(&target, &arm::home_seed(), 500)
}

impl World {
    /// A world reset to `scene`.
    pub fn new(cfg: SimConfig, scene: &SceneSpec) -> Result<World, SimError> {
        let world_from_base =
            Isometry3::translation(BASE_IN_WORLD[0], BASE_IN_WORLD[1], BASE_IN_WORLD[2]);
        let camera = cfg.camera.clone().map(Camera::new).transpose()?;
        if !(cfg.control_hz.is_finite() && cfg.control_hz > 0.0 && cfg.substeps > 0) {
            return Err(SimError::BadConfig(
                "control rate and substeps must be positive".into(),
            ));
        }
        let mut world = World {
            cfg,
            phys: PhysicsWorld::new(),
            world_from_base,
            q: [0.0; DOF],
            qd: [0.0; DOF],
            links: Vec::new(),
            objects: Vec::new(),
            suction: false,
            held: None,
            tick: 0,
            scene: SceneSpec::default(),
            camera,
        };
        world.reset(scene)?;
        Ok(world)
    }

    /// Starts a new episode: a fresh physics world with the scene's objects and the arm at
    /// home. On error the world is left as it was.
    pub fn reset(&mut self, scene: &SceneSpec) -> Result<(), SimError> {
        let layout = scene::layout(scene)?;
        let mut phys = PhysicsWorld::new();
        phys.gravity = Vector::new(0.0, 0.0, -9.81);
        phys.integration_parameters.dt =
            (1.0 / (self.cfg.control_hz * self.cfg.substeps as f64)) as f32;

        insert_table(&mut phys);
        let q = home_joints(&self.world_from_base);
        let links = self.insert_arm(&mut phys, &q);
        let objects = layout
            .into_iter()
            .map(|(spec, at)| insert_object(&mut phys, spec, at))
            .collect();

        self.phys = phys;
        self.q = q;
        self.qd = [0.0; DOF];
        self.links = links;
        self.objects = objects;
        self.suction = false;
        self.held = None;
        self.tick = 0;
        self.scene = scene.clone();
        // Let the objects settle on the table before the first tick.
        for _ in 0..2 {
            self.phys.step();
        }
        Ok(())
    }

    /// The arm's links at joints `q`: kinematic bodies, the last one the suction cup.
    fn insert_arm(&self, phys: &mut PhysicsWorld, q: &Joints) -> Vec<RigidBodyHandle> {
        let frames = self.world_frames(q);
        let mut links = Vec::new();
        for (i, &(a, b, r)) in LINKS.iter().enumerate() {
            let cup = i == LINKS.len() - 1;
            let pose = link_pose(&frames[a], &frames[b]);
            let body = phys.insert_body(
                RigidBodyBuilder::kinematic_position_based().pose(pose_to_glam(&pose)),
            );
            let half =
                (frames[b].translation.vector - frames[a].translation.vector).norm() as f32 / 2.0;
            let groups = if cup {
                InteractionGroups::new(G_CUP, G_OBJ, InteractionTestMode::And)
            } else {
                InteractionGroups::new(G_ARM, Group::NONE, InteractionTestMode::And)
            };
            let shape = if cup {
                ColliderBuilder::cylinder(half, r)
            } else {
                ColliderBuilder::capsule_y(half, r)
            };
            phys.insert_collider(
                shape.collision_groups(groups).user_data(pack_rgb(if cup {
                    CUP_RGB
                } else {
                    ARM_RGB
                })),
                Some(body),
            );
            links.push(body);
        }

        links
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Control ticks since the reset.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated seconds since the reset.
    pub fn sim_time(&self) -> f64 {
        self.tick as f64 / self.cfg.control_hz
    }

    /// The scene of the current episode.
    pub fn scene(&self) -> &SceneSpec {
        &self.scene
    }

    fn world_frames(&self, q: &Joints) -> Vec<Isometry3<f64>> {
        arm::frames(q)
            .iter()
            .map(|f| self.world_from_base * f)
            .collect()
    }

    /// Pose of the cup tip in the world frame.
    pub fn world_from_tool(&self) -> Isometry3<f64> {
        self.world_from_base * arm::forward(&self.q)
    }

    /// Yaw of the cup about the world vertical.
    pub fn tool_yaw(&self) -> f64 {
        arm::yaw_of(&self.world_from_tool().rotation)
    }

    /// Joint positions.
    pub fn joints(&self) -> Joints {
        self.q
    }

    /// Name of the object held, if any.
    pub fn held(&self) -> Option<&str> {
        self.held.map(|h| self.objects[h.object].spec.name.as_str())
    }

    /// Paints the object `name` in `rgb` for the camera from now on; its name, physics
    /// and state stay as they are (training data repaints the objects a task does not
    /// name: `sayzen_skills::data`). Returns whether there is such an object.
    pub fn repaint(&mut self, name: &str, rgb: [f32; 3]) -> bool {
        let Some(body) = self
            .objects
            .iter()
            .find(|o| o.spec.name == name)
            .map(|o| o.body)
        else {
            return false;
        };
        let (packed, handles) = (pack_rgb(rgb), self.phys.bodies[body].colliders().to_vec());
        for h in handles {
            if let Some(c) = self.phys.colliders.get_mut(h) {
                c.user_data = packed;
            }
        }
        true
    }

    /// Objects with their world poses, in scene order.
    pub fn objects(&self) -> Vec<(ObjectSpec, Isometry3<f64>)> {
        self.objects
            .iter()
            .map(|o| {
                (
                    o.spec.clone(),
                    pose_to_na(self.phys.bodies[o.body].position()),
                )
            })
            .collect()
    }

    /// Advances one control tick, in named phases: clip the action, let go (so that a
    /// dropped object falls during this tick), solve IK for the moved tool pose, move the
    /// joints within their velocity limits over the physics substeps, then try to grasp.
    pub fn step(&mut self, action: &Action) {
        let d = self.clipped(action);
        if !action.suction {
            self.release();
        }
        self.suction = action.suction;
        let goal = self.joint_goal(d);
        self.move_joints(&goal);
        if self.suction && self.held.is_none() {
            self.try_grasp();
        }
        self.tick += 1;
    }

    /// The action's motion `[dx, dy, dz, dyaw]`, each within its largest step (and 0
    /// where it is not a number).
    fn clipped(&self, action: &Action) -> [f64; 4] {
        let clip = |v: f64, m: f64| if v.is_finite() { v.clamp(-m, m) } else { 0.0 };
        let [mx, my, mz, myaw] = self.cfg.max_step;
        [
            clip(action.dx, mx),
            clip(action.dy, my),
            clip(action.dz, mz),
            clip(action.dyaw, myaw),
        ]
    }

    /// The joint angles that put the tool at its pose moved by `d`, within the
    /// workspace (IK from the current angles).
    fn joint_goal(&self, d: [f64; 4]) -> arm::Joints {
        let tool = self.world_from_tool();
        let mut p = tool.translation.vector + Vector3::new(d[0], d[1], d[2]);
        for (axis, [lo, hi]) in WORKSPACE.iter().enumerate() {
            p[axis] = p[axis].clamp(*lo, *hi);
        }
        let yaw = wrap_angle(arm::yaw_of(&tool.rotation) + d[3]);
        let target = self.world_from_base.inverse()
            * Isometry3::from_parts(Translation3::from(p), arm::down_with_yaw(yaw));
        arm::inverse(&target, &self.q, 30)
    }

    /// The physics substeps of one tick: each joint moves toward `goal` at most at its
    /// velocity limit, the links (and a held object) follow, the world steps; then the
    /// joint velocities are the tick's mean.
    fn move_joints(&mut self, goal: &arm::Joints) {
        let dt = self.phys.integration_parameters.dt as f64;
        let q_start = self.q;
        for _ in 0..self.cfg.substeps {
            for ((q, g), v) in self.q.iter_mut().zip(goal.iter()).zip(arm::MAX_VELOCITY) {
                let max = v * dt;
                *q += (g - *q).clamp(-max, max);
            }
            self.place_links();
            self.phys.step();
        }
        let tick_dt = 1.0 / self.cfg.control_hz;
        for ((qd, q), q0) in self.qd.iter_mut().zip(self.q.iter()).zip(q_start.iter()) {
            *qd = (q - q0) / tick_dt;
        }
    }

    fn place_links(&mut self) {
        let frames = self.world_frames(&self.q);
        for (i, &(a, b, _)) in LINKS.iter().enumerate() {
            let pose = link_pose(&frames[a], &frames[b]);
            self.phys.bodies[self.links[i]].set_next_kinematic_position(pose_to_glam(&pose));
        }
        if let Some(h) = self.held {
            let pose = frames[DOF + 1] * h.tool_from_object;
            self.phys.bodies[self.objects[h.object].body]
                .set_next_kinematic_position(pose_to_glam(&pose));
        }
    }

    fn release(&mut self) {
        if let Some(h) = self.held.take() {
            let body = &mut self.phys.bodies[self.objects[h.object].body];
            body.set_body_type(RigidBodyType::Dynamic, true);
            body.set_linvel(Vector::ZERO, true);
            body.set_angvel(Vector::ZERO, true);
        }
    }

    /// The block whose top face the cup tip touches, if any.
    fn touched_block(&self) -> Option<usize> {
        let tool = self.world_from_tool();
        let cup_axis = tool.rotation * Vector3::z();
        if cup_axis.z > -(25f64.to_radians().cos()) {
            return None; // the cup is not pointing down
        }
        let tip = tool.translation.vector;
        self.objects.iter().position(|o| {
            if o.spec.kind != ObjectKind::Block {
                return false;
            }
            let world_from_block = pose_to_na(self.phys.bodies[o.body].position());
            // The face of the block that points most nearly up is its top face.
            let up_in_block = world_from_block.rotation.inverse() * Vector3::z();
            let axis = up_in_block.iamax();
            let sign = up_in_block[axis].signum();
            if up_in_block[axis].abs() < 25f64.to_radians().cos() {
                return false;
            }
            let tip_in_block = world_from_block.inverse_transform_point(&tip.into());
            let height = sign * tip_in_block[axis] - BLOCK_HALF;
            let inside = (0..3)
                .filter(|&k| k != axis)
                .all(|k| tip_in_block[k].abs() <= BLOCK_HALF * 0.85);
            inside && (-0.006..=0.006).contains(&height)
        })
    }

    fn try_grasp(&mut self) {
        if let Some(i) = self.touched_block() {
            let body = &mut self.phys.bodies[self.objects[i].body];
            let world_from_object = pose_to_na(body.position());
            body.set_body_type(RigidBodyType::KinematicPositionBased, true);
            let tool_from_object = self.world_from_tool().inverse() * world_from_object;
            self.held = Some(Held {
                object: i,
                tool_from_object,
            });
        }
    }

    /// sha256 of the full physical state: tick, joints, gripper, every body's pose and
    /// velocity, as raw bits in a fixed order.
    pub fn state_hash(&self) -> String {
        let mut h = Sha256::new();
        h.update(self.tick.to_le_bytes());
        for v in self.q.iter().chain(self.qd.iter()) {
            h.update(v.to_bits().to_le_bytes());
        }
        h.update([
            self.suction as u8,
            self.held.map_or(255, |h| h.object as u8),
        ]);
        let bodies = self
            .links
            .iter()
            .chain(self.objects.iter().map(|o| &o.body));
        for &b in bodies {
            let body = &self.phys.bodies[b];
            let p = body.position();
            for v in [
                p.translation.x,
                p.translation.y,
                p.translation.z,
                p.rotation.x,
                p.rotation.y,
                p.rotation.z,
                p.rotation.w,
                body.linvel().x,
                body.linvel().y,
                body.linvel().z,
                body.angvel().x,
                body.angvel().y,
                body.angvel().z,
            ] {
                h.update(v.to_bits().to_le_bytes());
            }
        }
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Privileged world state.
    pub fn state(&self, header: Header) -> WorldState {
        WorldState {
            header,
            tick: self.tick,
            objects: self
                .objects()
                .into_iter()
                .map(|(spec, pose)| ObjectState {
                    name: spec.name,
                    kind: spec.kind,
                    color: spec.color,
                    pose: pose_to_msg(&pose),
                })
                .collect(),
            held: self.held().map(str::to_string),
            ee_pose: pose_to_msg(&self.world_from_tool()),
            episode: Some(self.scene.clone()),
            state_hash: self.state_hash(),
        }
    }

    /// Renders the camera, if the world has one.
    pub fn render(&self) -> Option<Frame> {
        self.camera.as_ref().map(|c| c.render(&self.phys))
    }

    /// The camera, if any.
    pub fn camera(&self) -> Option<&Camera> {
        self.camera.as_ref()
    }

    /// What the robot senses now, with the camera image if the world has a camera.
    pub fn observe(&self, header: Header) -> Observation {
        self.observe_with_frame(header).0
    }

    /// [`World::observe`], also handing back the rendered frame so a caller that
    /// draws it elsewhere (the Foxglove camera view) does not ray-cast twice.
    pub fn observe_with_frame(&self, header: Header) -> (Observation, Option<Frame>) {
        let frame = self.render();
        let tool = self.world_from_tool();
        let obs = Observation {
            header,
            tick: self.tick,
            sim_time: self.sim_time(),
            joints: JointState {
                names: arm::JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
                position: self.q.to_vec(),
                velocity: self.qd.to_vec(),
            },
            ee_pose: pose_to_msg(&tool),
            ee_yaw: arm::yaw_of(&tool.rotation),
            gripper: GripperState {
                suction: self.suction,
                holding: self.held().map(str::to_string),
            },
            camera: frame.as_ref().map(Frame::to_message),
            cmd: None,
            state_hash: self.state_hash(),
        };
        (obs, frame)
    }

    /// World poses of the arm's links with their radius and length, for drawing.
    pub fn link_poses(&self) -> Vec<(Isometry3<f64>, f64, f64)> {
        let frames = self.world_frames(&self.q);
        LINKS
            .iter()
            .map(|&(a, b, r)| {
                let len = (frames[b].translation.vector - frames[a].translation.vector).norm();
                (link_pose(&frames[a], &frames[b]), r as f64, len)
            })
            .collect()
    }
}

/// Wraps an angle to `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut a = a % two_pi;
    if a > std::f64::consts::PI {
        a -= two_pi;
    } else if a <= -std::f64::consts::PI {
        a += two_pi;
    }
    a
}

/// Pose of a capsule between two frame origins: centred, its local y axis along the segment.
fn link_pose(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Isometry3<f64> {
    let a = from.translation.vector;
    let b = to.translation.vector;
    let dir = b - a;
    let rot = UnitQuaternion::rotation_between(&Vector3::y(), &dir).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    Isometry3::from_parts(Translation3::from((a + b) / 2.0), rot)
}

mod build;
use build::{insert_object, insert_table};

#[cfg(test)]
mod tests;
