//! Key expressions of the sayzen bus, all under `sayzen/<robot>/`.
//!
//! This is the one place where a key is spelled. Actors build keys with [`Keys`]; tests and
//! tools use the same builders, so a renamed key cannot drift.

use thiserror::Error;

use crate::{
    Action, EpisodeSpec, Message, Observation, PlanEvent, RecorderStatus, SkillFeedback,
    SkillResult,
};

/// The root chunk of every sayzen key.
pub const ROOT: &str = "sayzen";
/// The default robot name.
pub const DEFAULT_ROBOT: &str = "bot";

/// Why a name cannot be used as one chunk of a key expression.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("`{name}` is not a valid key chunk: {reason}")]
pub struct KeyError {
    /// The name that was refused.
    pub name: String,
    /// What is wrong with it.
    pub reason: &'static str,
}

/// Checks that `name` can stand as one chunk of a zenoh key expression.
pub fn check_chunk(name: &str) -> Result<(), KeyError> {
    let fail = |reason| {
        Err(KeyError {
            name: name.to_string(),
            reason,
        })
    };
    if name.is_empty() {
        return fail("it is empty");
    }
    if name.len() > 128 {
        return fail("it is longer than 128 bytes");
    }
    if name.starts_with('@') {
        return fail("it starts with `@`");
    }
    if name
        .chars()
        .any(|c| matches!(c, '/' | '*' | '$' | '?' | '#') || c.is_whitespace() || c.is_control())
    {
        return fail("it holds one of `/ * $ ? #` or white space");
    }
    Ok(())
}

/// Key builders for one robot.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// Keys for robot `robot`; refused if the name is not a valid key chunk.
    pub fn new(robot: &str) -> Result<Self, KeyError> {
        check_chunk(robot)?;
        Ok(Keys {
            prefix: format!("{ROOT}/{robot}"),
        })
    }

    /// `sayzen/<robot>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn key(&self, rest: &str) -> String {
        format!("{}/{}", self.prefix, rest)
    }

    /// Everything of this robot: `sayzen/<robot>/**`.
    pub fn all(&self) -> String {
        self.key("**")
    }
    /// The key relative to `sayzen/<robot>/`, if `key` is under this robot.
    pub fn relative<'a>(&self, key: &'a str) -> Option<&'a str> {
        key.strip_prefix(self.prefix.as_str())?.strip_prefix('/')
    }

    /// `sim/obs`: observation every control tick.
    pub fn sim_obs(&self) -> String {
        self.key("sim/obs")
    }
    /// `sim/cmd`: actions for the robot.
    pub fn sim_cmd(&self) -> String {
        self.key("sim/cmd")
    }
    /// `sim/state`: world state queryable.
    pub fn sim_state(&self) -> String {
        self.key("sim/state")
    }
    /// `sim/reset`: episode reset queryable.
    pub fn sim_reset(&self) -> String {
        self.key("sim/reset")
    }
    /// `skills/<skill>/describe`.
    pub fn skill_describe(&self, skill: &str) -> String {
        self.key(&format!("skills/{skill}/describe"))
    }
    /// `skills/<skill>/affordance`.
    pub fn skill_affordance(&self, skill: &str) -> String {
        self.key(&format!("skills/{skill}/affordance"))
    }
    /// `skills/<skill>/goal`.
    pub fn skill_goal(&self, skill: &str) -> String {
        self.key(&format!("skills/{skill}/goal"))
    }
    /// `skills/<skill>/feedback/<goal>`.
    pub fn skill_feedback(&self, skill: &str, goal: &str) -> String {
        self.key(&format!("skills/{skill}/feedback/{goal}"))
    }
    /// `skills/<skill>/result/<goal>`.
    pub fn skill_result(&self, skill: &str, goal: &str) -> String {
        self.key(&format!("skills/{skill}/result/{goal}"))
    }
    /// `skills/<skill>/cancel`.
    pub fn skill_cancel(&self, skill: &str) -> String {
        self.key(&format!("skills/{skill}/cancel"))
    }
    /// `planner/instruct`.
    pub fn planner_instruct(&self) -> String {
        self.key("planner/instruct")
    }
    /// `planner/plans/<plan>` (use `*` to list all).
    pub fn planner_plan(&self, plan: &str) -> String {
        self.key(&format!("planner/plans/{plan}"))
    }
    /// `planner/events`.
    pub fn planner_events(&self) -> String {
        self.key("planner/events")
    }
    /// `planner/cancel`.
    pub fn planner_cancel(&self) -> String {
        self.key("planner/cancel")
    }
    /// `planner/answer`: an [`crate::AnswerRequest`] in, the same back (or an error).
    pub fn planner_answer(&self) -> String {
        self.key("planner/answer")
    }
    /// `viz/scene`: `foxglove.SceneUpdate`.
    pub fn viz_scene(&self) -> String {
        self.key("viz/scene")
    }
    /// `viz/tf`: `foxglove.FrameTransforms`.
    pub fn viz_tf(&self) -> String {
        self.key("viz/tf")
    }
    /// `viz/camera`: `foxglove.RawImage`.
    pub fn viz_camera(&self) -> String {
        self.key("viz/camera")
    }
    /// `viz/log`: `foxglove.Log`.
    pub fn viz_log(&self) -> String {
        self.key("viz/log")
    }
    /// `recorder/status`: recorder statistics queryable.
    pub fn recorder_status(&self) -> String {
        self.key("recorder/status")
    }
    /// `sim/episode`: the episode spec, published on every reset (so recordings hold it).
    pub fn sim_episode(&self) -> String {
        self.key("sim/episode")
    }
    /// `recorder/stats`: the recorder's per-channel counters, published every second.
    pub fn recorder_stats(&self) -> String {
        self.key("recorder/stats")
    }
    /// `replay/control`: pause, resume, seek and status of a running `sayzen replay`.
    pub fn replay_control(&self) -> String {
        self.key("replay/control")
    }
    /// `status/<actor>`: an actor's counters (messages handled, malformed payloads refused).
    pub fn actor_status(&self, actor: &str) -> String {
        self.key(&format!("status/{actor}"))
    }
    /// `alive/<actor>/<id>`: liveliness token of one running actor.
    pub fn alive(&self, actor: &str, id: &str) -> String {
        self.key(&format!("alive/{actor}/{id}"))
    }
    /// `alive/**`: all liveliness tokens of this robot.
    pub fn alive_all(&self) -> String {
        self.key("alive/**")
    }
}

/// The schema name of what is published on `relative` (a key below `sayzen/<robot>/`),
/// or `None` for a key that carries no publication.
pub fn schema_of(relative: &str) -> Option<&'static str> {
    let parts: Vec<&str> = relative.split('/').collect();
    Some(match parts.as_slice() {
        ["sim", "obs"] => Observation::NAME,
        ["sim", "cmd"] => Action::NAME,
        ["sim", "episode"] => EpisodeSpec::NAME,
        ["skills", _, "feedback", _] => SkillFeedback::NAME,
        ["skills", _, "result", _] => SkillResult::NAME,
        ["planner", "events"] => PlanEvent::NAME,
        ["recorder", "stats"] => RecorderStatus::NAME,
        ["viz", "scene"] => "foxglove.SceneUpdate",
        ["viz", "tf"] => "foxglove.FrameTransforms",
        ["viz", "camera"] => "foxglove.RawImage",
        ["viz", "log"] => "foxglove.Log",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_live_under_the_robot() {
        let k = Keys::new("bot").unwrap();
        assert_eq!(k.sim_obs(), "sayzen/bot/sim/obs");
        assert_eq!(
            k.skill_result("pick", "g1"),
            "sayzen/bot/skills/pick/result/g1"
        );
        assert_eq!(k.alive("sim", "0"), "sayzen/bot/alive/sim/0");
        assert_eq!(k.relative("sayzen/bot/viz/tf"), Some("viz/tf"));
        assert_eq!(k.relative("sayzen/other/viz/tf"), None);
        assert_eq!(
            schema_of("skills/pick/result/g1"),
            Some("sayzen.SkillResult")
        );
        assert_eq!(schema_of("viz/camera"), Some("foxglove.RawImage"));
        assert_eq!(schema_of("sim/state"), None);
    }

    #[test]
    fn bad_robot_names_are_refused() {
        for bad in ["", "@admin", "a/b", "a*", "x y", "$z"] {
            assert!(Keys::new(bad).is_err(), "{bad:?} accepted");
        }
    }
}
