//! A trained policy at work: its file, its camera, and one observation in, one action
//! out. A goal on the bus is [`crate::goal`]'s; closed-loop runs in the sim,
//! [`crate::rollout`]'s.

use std::path::Path;

use candle_core::{Device, Result, Tensor};
use sayzen_schemas::vocab::CameraSettings;
use sayzen_schemas::{Action, Header, Observation};
use sayzen_sim::experts::Task;
use serde::{Deserialize, Serialize};

pub use crate::condition::{condition, object_words};
use crate::error::SkillsError;
use crate::features::{self, from_bin, MAX_STEP, PROPRIO};
use crate::params::Params;
use crate::policy::{Policy, PolicyConfig};

mod camera;
pub use camera::{camera_before_zoom, check_camera, training_camera, CameraError};

/// A policy ready to act.
pub struct SkillPolicy {
    policy: Policy,
    /// The camera its training images came from.
    camera: CameraSettings,
    /// Probability above which the terminate head ends the skill.
    pub terminate_threshold: f32,
    /// How an action is read off the bins.
    pub decode: Decode,
}

/// How an action is read off the head's 256 bins per dimension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Decode {
    /// The most likely bin (RT-1).
    Argmax,
    /// The expected value under the bins' distribution.
    Mean,
}

/// The JSON file written beside the weights.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PolicyFile {
    /// Skill name.
    pub skill: String,
    /// Network shape.
    pub config: PolicyConfig,
    /// The camera the training images came from; a file without one was trained before
    /// the field existed, with [`camera_before_zoom`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraSettings>,
}

impl SkillPolicy {
    /// A policy from a network trained on [`training_camera`]'s images.
    pub fn new(policy: Policy) -> SkillPolicy {
        SkillPolicy {
            policy,
            camera: training_camera(),
            terminate_threshold: 0.5,
            // Measured: with the true object position, 46/50 picks against 27/50 by
            // argmax (docs/SKILLS.md).
            decode: Decode::Mean,
        }
    }

    /// The policy network `cfg` built again from trained `params` ([`Policy::rebuilt`]):
    /// what its saved file loads as.
    pub fn from_params(cfg: &PolicyConfig, params: &Params) -> Result<SkillPolicy> {
        Ok(SkillPolicy::new(Policy::rebuilt(cfg, params)?))
    }

    /// Loads `<stem>.safetensors` with its `<stem>.json`.
    pub fn load(weights: &Path) -> Result<SkillPolicy> {
        let (net, _, camera) = SkillPolicy::load_file(weights)?;
        if net.config().head != crate::policy::Head::Action {
            return Err(SkillsError::WrongHead {
                path: weights.display().to_string(),
                want: "policy",
                why: "it has a value head",
            }
            .into());
        }
        Ok(SkillPolicy {
            camera,
            ..SkillPolicy::new(net)
        })
    }

    /// The camera this policy's training images came from.
    pub fn camera(&self) -> &CameraSettings {
        &self.camera
    }

    /// [`check_camera`] for this policy.
    pub fn check_camera(
        &self,
        sim: Option<&CameraSettings>,
    ) -> std::result::Result<(), CameraError> {
        check_camera(&self.camera, sim)
    }

    /// The network of `<stem>.safetensors` and its `<stem>.json`, whatever its head.
    pub fn load_network(weights: &Path) -> Result<Policy> {
        Ok(SkillPolicy::load_with_params(weights)?.0)
    }

    /// [`SkillPolicy::load_network`], with the parameters it was built from (what a value
    /// network starts from).
    pub fn load_with_params(weights: &Path) -> Result<(Policy, Params)> {
        let (net, params, _) = SkillPolicy::load_file(weights)?;
        Ok((net, params))
    }

    /// The network, its parameters and the camera its training images came from (the
    /// JSON file's, or [`camera_before_zoom`] for a file from before the field).
    pub(crate) fn load_file(weights: &Path) -> Result<(Policy, Params, CameraSettings)> {
        let cfg_path = weights.with_extension("json");
        let text =
            std::fs::read_to_string(&cfg_path).map_err(|e| SkillsError::file(&cfg_path, e))?;
        let file: PolicyFile =
            serde_json::from_str(&text).map_err(|e| SkillsError::file(&cfg_path, e))?;
        let mut p = Params::load(weights).map_err(|e| SkillsError::file(weights, e))?;
        let net = Policy::new(&file.config, &mut p)?;
        Ok((net, p, file.camera.unwrap_or_else(camera_before_zoom)))
    }

    /// The network itself.
    pub fn network(&self) -> &Policy {
        &self.policy
    }

    /// The network's configuration.
    pub fn config(&self) -> &PolicyConfig {
        self.policy.config()
    }

    /// The conditioning vector for `task` said as `text` ([`condition`]).
    pub fn condition(
        &self,
        task: &Task,
        text: &str,
        embed: impl FnMut(&str) -> Result<Vec<f32>>,
    ) -> Result<Vec<f32>> {
        condition(self.policy.config(), task, text, embed)
    }

    /// The action for `obs`, and whether the skill says it is done.
    pub fn act(&self, obs: &Observation, cond: &[f32]) -> Result<(Action, f32)> {
        self.act_given(obs, cond, None)
    }

    /// [`SkillPolicy::act`], with the object keypoint replaced by `given` (its image
    /// position in [-1, 1]) when there is one: a diagnostic that tells perception errors
    /// from control errors (`--example hovertrace`), never used by a skill.
    pub fn act_given(
        &self,
        obs: &Observation,
        cond: &[f32],
        given: Option<[f32; 2]>,
    ) -> Result<(Action, f32)> {
        let (image, proprio, cond) = self.inputs(obs, cond)?;
        let given = given
            .map(|g| Tensor::from_vec(g.to_vec(), (1, 2), &Device::Cpu))
            .transpose()?;
        let (logits, _) = self
            .policy
            .forward_parts(&image, &proprio, &cond, given.as_ref())?;
        let d = Policy::decode(&logits)?.remove(0);
        let value = |k: usize| match self.decode {
            Decode::Argmax => from_bin(d.bins[k], MAX_STEP[k]),
            Decode::Mean => {
                ((d.expected[k] as f64 + 0.5) / features::BINS as f64 * 2.0 - 1.0) * MAX_STEP[k]
            }
        };
        let action = Action {
            header: Header::new("policy"),
            dx: value(0),
            dy: value(1),
            dz: value(2),
            dyaw: value(3),
            suction: d.suction > 0.5,
        };
        Ok((action, d.terminate))
    }

    /// Where the network thinks the instruction's object is in `obs` (image position in
    /// [-1, 1]): the trunk's keypoint, and the best estimate (the finer keypoint where
    /// the network has one, else the trunk's). For diagnostics (`--example kperror`,
    /// `hovertrace`).
    pub fn keypoints(&self, obs: &Observation, cond: &[f32]) -> Result<([f32; 2], [f32; 2])> {
        let (image, proprio, cond) = self.inputs(obs, cond)?;
        let (_, estimate) = self
            .policy
            .forward_with_keypoints(&image, &proprio, &cond)?;
        let row = |t: &Tensor| -> Result<[f32; 2]> {
            let v = t.to_vec2::<f32>()?;
            Ok([v[0][0], v[0][1]])
        };
        Ok((row(&estimate.position)?, row(estimate.best())?))
    }

    /// The network's inputs for one observation: image (1, 4, S, S), proprioception
    /// (1, 7), conditioning (1, D).
    fn inputs(&self, obs: &Observation, cond: &[f32]) -> Result<(Tensor, Tensor, Tensor)> {
        let side = self.policy.config().side as u32;
        let frame = features::frame(obs, (side, side)).map_err(candle_core::Error::wrap)?;
        let dev = Device::Cpu;
        let mut image = Vec::new();
        frame.push_image(&mut image);
        let s = side as usize;
        let image = Tensor::from_vec(image, (1, features::CHANNELS, s, s), &dev)?;
        let proprio = Tensor::from_vec(frame.proprio.to_vec(), (1, PROPRIO), &dev)?;
        let cond = Tensor::from_vec(cond.to_vec(), (1, cond.len()), &dev)?;
        Ok((image, proprio, cond))
    }
}
