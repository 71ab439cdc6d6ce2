//! The names actors go by on the bus (`alive/<actor>/<id>`, `status/<actor>`, header
//! sources).

/// The sim actor.
pub const SIM: &str = "sim";
/// The planner actor.
pub const PLANNER: &str = "planner";
/// The recorder actor.
pub const RECORDER: &str = "recorder";

/// The actor that hosts `skill`: `skills-<skill>`.
pub fn skill_actor(skill: &str) -> String {
    format!("skills-{skill}")
}

/// The id of step `index` of plan `plan` as a skill goal: `<plan>-<index>`.
pub fn goal_id(plan: &str, index: usize) -> String {
    format!("{plan}-{index}")
}

/// The skill an actor name hosts (`skills-pick` → `pick`); `None` for other actors.
pub fn skill_of_actor(actor: &str) -> Option<&str> {
    actor.strip_prefix("skills-")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skill_actor_names_round_trip() {
        assert_eq!(skill_actor("pick"), "skills-pick");
        assert_eq!(skill_of_actor(&skill_actor("place")), Some("place"));
        assert_eq!(skill_of_actor(SIM), None);
    }
}
