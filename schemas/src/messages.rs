//! The sayzen message types of DESIGN.md, one struct per payload.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::{Header, Message};

macro_rules! message {
    ($($ty:ident => $name:literal),* $(,)?) => {
        $(impl Message for $ty {
            const NAME: &'static str = $name;
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        })*
        /// Schema names of every sayzen message type, with their JSON Schemas.
        pub fn all_schemas() -> Vec<(&'static str, String)> {
            vec![$(($name, <$ty as Message>::json_schema())),*]
        }
    };
}

/// The one list of sayzen's message types and their schema names: `with_messages!(m)`
/// calls macro `m` with `Type => "name", …`. Every list of the types is made from it:
/// their [`Message`] impls and [`all_schemas`] here, `fuzz::decode_all`, the decode tests,
/// and the schema names `keys::schema_of` gives.
macro_rules! with_messages {
    ($then:ident) => {
        $then! {
            Observation => "sayzen.Observation",
            Action => "sayzen.Action",
            WorldState => "sayzen.WorldState",
            EpisodeSpec => "sayzen.EpisodeSpec",
            SkillSpec => "sayzen.SkillSpec",
            AffordanceRequest => "sayzen.AffordanceRequest",
            AffordanceReply => "sayzen.AffordanceReply",
            SkillGoal => "sayzen.SkillGoal",
            GoalReply => "sayzen.GoalReply",
            SkillFeedback => "sayzen.SkillFeedback",
            SkillResult => "sayzen.SkillResult",
            CancelRequest => "sayzen.CancelRequest",
            AnswerRequest => "sayzen.AnswerRequest",
            Instruction => "sayzen.Instruction",
            InstructReply => "sayzen.InstructReply",
            PlanStatus => "sayzen.PlanStatus",
            PlanEvent => "sayzen.PlanEvent",
            RecorderStatus => "sayzen.RecorderStatus",
            ActorStatus => "sayzen.ActorStatus",
            ErrorReply => "sayzen.ErrorReply",
            ReplayControl => "sayzen.ReplayControl",
            ReplayStatus => "sayzen.ReplayStatus",
        }
    };
}
pub(crate) use with_messages;

with_messages!(message);

/// A pose in the world frame: position in metres and orientation as a unit quaternion
/// `[x, y, z, w]`.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose {
    /// Position `[x, y, z]` in metres.
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

/// Joint positions (rad) and velocities (rad/s) of the arm, base to wrist.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct JointState {
    /// Joint names, base to wrist.
    pub names: Vec<String>,
    /// Positions in radians.
    pub position: Vec<f64>,
    /// Velocities in radians per second.
    pub velocity: Vec<f64>,
}

/// State of the suction gripper.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct GripperState {
    /// Suction switched on.
    pub suction: bool,
    /// Name of the object held, if any.
    pub holding: Option<String>,
}

/// One RGB-D frame. `rgb` is `rgb8` row-major, base64; `depth` is little-endian `f32`
/// metres along the optical axis (0 where nothing was hit), base64.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct CameraImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGB bytes, base64.
    pub rgb: String,
    /// Depth as little-endian f32 metres, base64.
    pub depth: String,
}

/// `sim/obs`: what the robot senses at one control tick.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct Observation {
    /// Common header.
    pub header: Header,
    /// Control tick.
    pub tick: u64,
    /// Simulated time in seconds.
    pub sim_time: f64,
    /// Arm joints.
    pub joints: JointState,
    /// Pose of the suction cup in the world frame.
    pub ee_pose: Pose,
    /// Yaw of the cup about the world z axis, radians.
    pub ee_yaw: f64,
    /// Gripper.
    pub gripper: GripperState,
    /// Camera frame, if the camera is on.
    pub camera: Option<CameraImage>,
    /// The `sim/cmd` applied in the step that led here (`None`: the sim held still, the
    /// suction as it was). `sayzen verify` applies the same commands at the same ticks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cmd: Option<CmdRef>,
    /// Hash of the full physical state after this tick (hex sha256).
    #[serde(default)]
    pub state_hash: String,
}

/// Which message a `sim/cmd` was: its sender and sequence number.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Eq, Default)]
pub struct CmdRef {
    /// `header.source` of the command.
    pub source: String,
    /// `header.seq` of the command.
    pub seq: u64,
}

/// `sim/cmd`: one end-effector delta, clipped by the sim to its maximum step.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct Action {
    /// Common header; `goal` names the skill goal that sent it.
    pub header: Header,
    /// Delta x in metres.
    pub dx: f64,
    /// Delta y in metres.
    pub dy: f64,
    /// Delta z in metres.
    pub dz: f64,
    /// Delta yaw in radians.
    pub dyaw: f64,
    /// Suction on (true) or off.
    pub suction: bool,
}

/// What an object is.
#[derive(
    Serialize, Deserialize, JsonSchema, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord,
)]
#[serde(rename_all = "lowercase")]
pub enum ObjectKind {
    /// A 4 cm cube.
    Block,
    /// A bowl a block can rest inside.
    Bowl,
}

/// One object of the world.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq)]
pub struct ObjectState {
    /// Name, e.g. `blue block`.
    pub name: String,
    /// Block or bowl.
    pub kind: ObjectKind,
    /// Colour word, e.g. `blue`.
    pub color: String,
    /// Pose in the world frame.
    pub pose: Pose,
}

/// `sim/state`: privileged world state.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct WorldState {
    /// Common header.
    pub header: Header,
    /// Control tick.
    pub tick: u64,
    /// Objects on the table, in spec order.
    pub objects: Vec<ObjectState>,
    /// The object held by the gripper, if any.
    pub held: Option<String>,
    /// Pose of the suction cup.
    pub ee_pose: Pose,
    /// The episode this world was reset with.
    pub episode: Option<SceneSpec>,
    /// Hash of the full physical state (hex sha256), for determinism checks.
    pub state_hash: String,
}

/// A scene: objects by name, a seed for their positions, optional pinned positions.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct SceneSpec {
    /// Objects on the table, e.g. `["red block", "green bowl"]`.
    pub objects: Vec<String>,
    /// Seed of the random placement.
    #[serde(default)]
    pub seed: u64,
    /// Pinned `[x, y]` table positions in metres, by object name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poses: Option<BTreeMap<String, [f64; 2]>>,
}

/// `sim/reset` request: the episode to start.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct EpisodeSpec {
    /// Common header.
    pub header: Header,
    /// The scene.
    pub scene: SceneSpec,
    /// The sim's settings (control rate, substeps, step limits, camera), as the sim
    /// publishes them on `sim/episode`; ignored in a `sim/reset` request.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim: Option<crate::vocab::SimSettings>,
    /// The build of the sim that ran the episode (`sayzen <version>`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<String>,
    /// What advanced the ticks (`None`: recorded before the sim said).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock: Option<crate::vocab::Clock>,
}

impl EpisodeSpec {
    /// A `sim/reset` request for `scene`.
    pub fn request(header: Header, scene: SceneSpec) -> Self {
        EpisodeSpec {
            header,
            scene,
            sim: None,
            build: None,
            clock: None,
        }
    }
}

/// Kind of argument a skill template takes.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ArgKind {
    /// A block on the table.
    Block,
    /// A bowl.
    Bowl,
    /// A table zone: left, right, top, bottom, middle.
    Zone,
}

/// `skills/<skill>/describe` reply.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct SkillSpec {
    /// Common header.
    pub header: Header,
    /// Skill name, e.g. `pick`.
    pub name: String,
    /// Language templates with `{}` for the argument, e.g. `pick up the {}`.
    pub templates: Vec<String>,
    /// Argument kind of each template.
    pub args: Vec<ArgKind>,
}

/// `skills/<skill>/affordance` request.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct AffordanceRequest {
    /// Common header.
    pub header: Header,
    /// Candidate skill texts.
    pub candidates: Vec<String>,
}

/// `skills/<skill>/affordance` reply: one value in `[0, 1]` per candidate.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct AffordanceReply {
    /// Common header.
    pub header: Header,
    /// Values in candidate order.
    pub values: Vec<f64>,
}

/// `skills/<skill>/goal` request.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct SkillGoal {
    /// Common header.
    pub header: Header,
    /// Goal id, unique per goal.
    pub goal_id: String,
    /// Plan the goal belongs to.
    pub plan_id: String,
    /// The skill text, e.g. `pick up the blue block`.
    pub text: String,
    /// The skill actor instance that is to take it (the id in its
    /// `alive/skills-<skill>/<instance>` token); the others ignore it. `None`: every
    /// instance that hears the query takes it (zenoh sends a query to every matching
    /// queryable), so a client should name one when several may run.
    #[serde(default)]
    pub instance: Option<String>,
}

/// `skills/<skill>/goal` reply.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct GoalReply {
    /// Common header.
    pub header: Header,
    /// Goal id echoed.
    pub goal_id: String,
    /// Accepted or not.
    pub accepted: bool,
    /// Why not, when refused.
    pub reason: Option<String>,
    /// The zenoh session id of the skill actor that took the goal: its liveliness token
    /// is `alive/skills-<skill>/<instance>`, which the planner watches while the goal runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
}

/// `skills/<skill>/feedback/<goal>`: progress while a goal runs.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct SkillFeedback {
    /// Common header.
    pub header: Header,
    /// Goal id.
    pub goal_id: String,
    /// Ticks run so far.
    pub ticks: u64,
    /// Phase or note, e.g. `descending`.
    pub phase: String,
}

/// How a skill goal ended.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The skill reached its goal.
    #[default]
    Succeeded,
    /// The skill gave up or ran out of ticks.
    Failed,
    /// The goal was cancelled.
    Cancelled,
}

impl std::fmt::Display for Outcome {
    /// `succeeded`, `failed` or `cancelled`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Outcome::Succeeded => "succeeded",
            Outcome::Failed => "failed",
            Outcome::Cancelled => "cancelled",
        })
    }
}

/// `skills/<skill>/result/<goal>`.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct SkillResult {
    /// Common header.
    pub header: Header,
    /// Goal id.
    pub goal_id: String,
    /// How it ended.
    pub outcome: Outcome,
    /// Ticks it ran.
    pub ticks: u64,
    /// Why, in words.
    pub reason: String,
}

/// A cancel request (`skills/<skill>/cancel`, `planner/cancel`): the id to cancel.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct CancelRequest {
    /// Common header.
    pub header: Header,
    /// Goal or plan id.
    pub id: String,
}

/// `planner/answer` request: which option of a plan's question is meant.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct AnswerRequest {
    /// Common header.
    pub header: Header,
    /// The plan that asks.
    pub plan_id: String,
    /// The option meant, counted from 1 as the question lists them; `None`: none of
    /// them (the plan is refused).
    #[serde(default)]
    pub option: Option<usize>,
}

/// `planner/instruct` request.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct Instruction {
    /// Common header.
    pub header: Header,
    /// The instruction, e.g. `put the blue block in the green bowl`.
    pub text: String,
    /// Success predicates to check when the plan ends, if known.
    #[serde(default)]
    pub success: Vec<String>,
}

/// `planner/instruct` reply.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct InstructReply {
    /// Common header.
    pub header: Header,
    /// Plan id, when accepted.
    pub plan_id: Option<String>,
    /// Why refused.
    pub reason: Option<String>,
}

/// One scored candidate of a planning step.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct ScoredCandidate {
    /// Candidate skill text.
    pub text: String,
    /// Language-model log-likelihood.
    pub llm_logprob: f64,
    /// Normalised language-model probability.
    pub llm_prob: f64,
    /// Affordance in `[0, 1]`.
    pub affordance: f64,
    /// Combined score.
    pub score: f64,
}

/// One step of a plan.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct PlanStep {
    /// The chosen skill text.
    pub text: String,
    /// The whole scored table.
    pub candidates: Vec<ScoredCandidate>,
    /// How the step ended, once it has.
    pub outcome: Option<Outcome>,
    /// Goal id the step ran as.
    pub goal_id: Option<String>,
}

/// State of a plan.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
#[serde(tag = "state", rename_all = "lowercase")]
pub enum PlanState {
    /// Received, not yet planned.
    #[default]
    Accepted,
    /// Scoring the next step.
    Planning,
    /// Waiting for the user to say which option is meant (`planner/answer`).
    Asking {
        /// The question, in words.
        question: String,
        /// The options, in the order an answer counts them from 1.
        options: Vec<String>,
    },
    /// Running step `step` (0-based).
    Executing {
        /// Index of the running step.
        step: usize,
    },
    /// Ended with "done" (and the predicates held, when known).
    Succeeded,
    /// Ended without success.
    Failed {
        /// Why.
        reason: String,
    },
    /// Cancelled by a user.
    Cancelled,
}

impl std::fmt::Display for PlanState {
    /// In words: `accepted`, `planning`, `executing step 2`, `succeeded`, `failed: …`,
    /// `cancelled`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlanState::Accepted => f.write_str("accepted"),
            PlanState::Planning => f.write_str("planning"),
            PlanState::Asking { question, .. } => write!(f, "asking: {question}"),
            PlanState::Executing { step } => write!(f, "executing step {}", step + 1),
            PlanState::Succeeded => f.write_str("succeeded"),
            PlanState::Failed { reason } => write!(f, "failed: {reason}"),
            PlanState::Cancelled => f.write_str("cancelled"),
        }
    }
}

/// `planner/plans/<plan>` reply.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct PlanStatus {
    /// Common header.
    pub header: Header,
    /// Plan id.
    pub plan_id: String,
    /// The instruction.
    pub instruction: String,
    /// Current state.
    pub state: PlanState,
    /// Steps so far with their score tables.
    pub steps: Vec<PlanStep>,
}

/// What happened in a plan.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum PlanEventKind {
    /// The plan started: what `sayzen verify` needs to score it again.
    PlanStarted {
        /// The instruction.
        instruction: String,
        /// How it is scored.
        scoring: ScoringInfo,
    },
    /// A step was chosen, with its score table.
    StepChosen {
        /// The step.
        step: PlanStep,
        /// The steps the language model was shown as done before this one.
        #[serde(default)]
        history: Vec<String>,
        /// The table's objects as the prompt named them (the `scene-1` format; empty
        /// for the few-shot prompt).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        scene: Vec<String>,
        /// Whether "done" was ruled out of this table (the first step after a
        /// look-ahead).
        #[serde(default)]
        done_ruled_out: bool,
    },
    /// A step started as a goal.
    StepStarted {
        /// Index.
        index: usize,
        /// Goal id.
        goal_id: String,
        /// The skill actor (zenoh session id) that took the goal.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        instance: Option<String>,
    },
    /// A step finished.
    StepFinished {
        /// Index.
        index: usize,
        /// Outcome.
        outcome: Outcome,
        /// Why it failed, when it did not end with a skill result (the skill actor died,
        /// refused, did not answer).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reason: Option<String>,
    },
    /// The planner asks which option is meant; the plan waits (`planner/answer`).
    Question {
        /// The step the question is about (0-based, counting the steps that ran).
        step: usize,
        /// The steps planned before it.
        #[serde(default)]
        history: Vec<String>,
        /// The question, in words.
        question: String,
        /// The options, in the order an answer counts them from 1.
        options: Vec<String>,
    },
    /// The user answered: the option chosen (`None`: none of them).
    Answered {
        /// The option's text.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        option: Option<String>,
    },
    /// The plan ended.
    PlanDone {
        /// Final state.
        state: PlanState,
    },
}

/// How a planner scores: the model (by content hash) and the selection settings.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct ScoringInfo {
    /// The language model file's name.
    pub model: String,
    /// sha256 of the language model file (hex).
    pub model_sha256: String,
    /// Length normalisation: `sum`, `mean` or `trie`.
    pub normalise: String,
    /// Affordances asked (false: every affordance 1).
    pub affordances: bool,
    /// How a step is chosen from its table: `best` (highest score) or `descend` (word by
    /// word into the branch of highest summed score). Recordings made before this field
    /// chose `best`.
    #[serde(default = "choose_best")]
    pub choose: String,
    /// The adapter merged into the model: its file's name (empty: the base model).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub adapter: String,
    /// sha256 of the adapter file (hex; empty: none).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub adapter_sha256: String,
    /// The prompt format: `few-shot` (the base model's, and recordings made before this
    /// field) or `scene-1` (a tuned model's: the table's objects before the instruction).
    #[serde(default = "few_shot")]
    pub format: String,
    /// The products that ran the model: `f32`, or the integer kernels on the GGUF's own
    /// weights, `int8-avx512-vnni`, `int8-avx2` or `int8-portable` (the same integers;
    /// the three give the same scores). Recordings made before this field ran `f32`.
    #[serde(default = "f32_kernel")]
    pub kernel: String,
    /// The calibrated `q̂` of the look-ahead's prediction sets (KnowNo): the planner
    /// asks and refuses by them. `None`: no sets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conformal_qhat: Option<f64>,
}

fn few_shot() -> String {
    "few-shot".into()
}

fn f32_kernel() -> String {
    "f32".into()
}

fn choose_best() -> String {
    "best".into()
}

/// `planner/events` publication.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq)]
pub struct PlanEvent {
    /// Common header.
    pub header: Header,
    /// Plan id.
    pub plan_id: String,
    /// What happened.
    pub kind: PlanEventKind,
}

/// Counters of one recorded channel.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct ChannelStats {
    /// Key expression.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages written.
    pub messages: u64,
    /// Payload bytes written.
    pub bytes: u64,
    /// Messages missing by header sequence number.
    pub gaps: u64,
}

/// `recorder/status` reply, and the recorder's stats channel.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct RecorderStatus {
    /// Common header.
    pub header: Header,
    /// The MCAP file being written.
    pub path: String,
    /// Per channel, in topic order.
    pub channels: Vec<ChannelStats>,
    /// Payloads that could not be read as their schema (still recorded).
    pub malformed: u64,
}

/// `status/<actor>` reply: an actor's counters.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct ActorStatus {
    /// Common header.
    pub header: Header,
    /// Actor name.
    pub actor: String,
    /// Messages handled per key (relative to `sayzen/<robot>/`).
    pub handled: BTreeMap<String, u64>,
    /// Malformed payloads refused per key.
    pub malformed: BTreeMap<String, u64>,
    /// Well-formed requests refused per key (an empty or huge instruction, an unknown
    /// plan id, …).
    #[serde(default)]
    pub refused: BTreeMap<String, u64>,
    /// The last refusal, in words.
    pub last_error: Option<String>,
}

/// Error reply of any queryable: what was wrong with the request.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct ErrorReply {
    /// Common header.
    pub header: Header,
    /// Short code: `malformed`, `version`, `unknown_id`, `refused`, `internal`.
    pub code: String,
    /// What happened, for a person.
    pub message: String,
}

/// What a `replay/control` query asks of a running replay.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq)]
#[serde(tag = "command", rename_all = "lowercase")]
pub enum ReplayCommand {
    /// Where the replay is.
    Status,
    /// Stop the clock.
    Pause,
    /// Start it again.
    Resume,
    /// Jump to a time.
    Seek {
        /// Seconds from the recording's start.
        seconds: f64,
    },
}

/// `replay/control` request.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq)]
pub struct ReplayControl {
    /// Common header.
    pub header: Header,
    /// What to do.
    pub command: ReplayCommand,
}

/// `replay/control` reply: where a replay is.
#[derive(Serialize, Deserialize, JsonSchema, Clone, Debug, PartialEq, Default)]
pub struct ReplayStatus {
    /// Common header.
    pub header: Header,
    /// The recording.
    pub file: String,
    /// Seconds from the recording's start of the playback clock.
    pub position_s: f64,
    /// Seconds of recording selected.
    pub duration_s: f64,
    /// Paused.
    pub paused: bool,
    /// Rate (0: as fast as possible).
    pub rate: f64,
    /// Messages published so far.
    pub sent: u64,
    /// Messages selected per loop.
    pub total: u64,
    /// Loops completed.
    pub loops: u64,
    /// The end was reached.
    pub finished: bool,
}
