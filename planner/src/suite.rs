//! Evaluation suites (JSON Lines, DESIGN.md): one episode per line, and how a plan is
//! judged against it symbolically.

use sayzen_schemas::vocab::Predicate;
use sayzen_schemas::{Outcome, PlanState, PlanStatus, SceneSpec, WorldState};
use serde::{Deserialize, Serialize};

use crate::select::DONE;
use crate::symbolic::Symbolic;

/// One episode of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Its id, unique in the suite.
    pub id: String,
    /// `seen`, `paraphrase`, `novel-combination`, `category`, `multi-step`, `spatial`,
    /// `infeasible`, or another.
    pub category: String,
    /// The instruction.
    pub instruction: String,
    /// What is on the table.
    pub scene: SceneSpec,
    /// Predicates that must hold when the plan ends.
    #[serde(default)]
    pub success: Vec<String>,
    /// `refuse` when the right answer is to refuse, `ask` when it is to ask which is
    /// meant (an ambiguous instruction).
    #[serde(default)]
    pub expect: Option<String>,
    /// For an ambiguous instruction, the option a user answers (from 1, as the question
    /// lists them); without it the user answers the option that brings the success
    /// predicates one step nearer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answer: Option<usize>,
}

impl Episode {
    /// Whether the right answer is to refuse.
    pub fn expects_refusal(&self) -> bool {
        self.expect.as_deref() == Some("refuse")
    }

    /// Whether the right answer is to ask which is meant.
    pub fn expects_question(&self) -> bool {
        self.expect.as_deref() == Some("ask")
    }

    /// What a user who wants this episode's predicates answers to a question about the
    /// step after `history` (the planned steps before it): the episode's `answer`, else
    /// the first option that leaves one step fewer to the predicates; `None` (none of
    /// these) when no option does.
    pub fn answer_for(&self, history: &[String], options: &[String]) -> Option<usize> {
        if let Some(n) = self.answer {
            return n.checked_sub(1).filter(|&k| k < options.len());
        }
        let goals = self.predicates().ok()?;
        let mut table = Symbolic::new(&self.scene.objects);
        for s in history {
            table.apply(s).ok()?;
        }
        crate::solve::right_steps(&table, &goals, options)
            .iter()
            .position(|&r| r)
    }

    /// Its predicates, parsed.
    pub fn predicates(&self) -> Result<Vec<Predicate>, sayzen_schemas::vocab::VocabError> {
        self.success.iter().map(|p| Predicate::parse(p)).collect()
    }

    /// How the episode went, from its plan's final status, the world at the end and
    /// whether the planner asked a question on the way. An ambiguous episode succeeds
    /// only if the planner asked.
    pub fn judge(
        &self,
        status: &PlanStatus,
        world: &WorldState,
        seconds: f64,
        asked: bool,
    ) -> EpisodeResult {
        let planned = planned_steps(status);
        let ran = status.steps.iter().filter(|s| s.goal_id.is_some()).count();
        let refused = ran == 0
            && matches!(&status.state, PlanState::Failed { reason } if reason.starts_with("refused"));
        let preds = self.predicates().unwrap_or_default();
        // A refusal episode succeeds only when the planner refused it: a failure before
        // the first step (a bus error, a missing observation) is no refusal.
        let execution_success = if self.expects_refusal() {
            refused
        } else {
            status.state == PlanState::Succeeded && preds.iter().all(|p| p.holds(world))
        };
        let must_ask = self.expects_question();
        EpisodeResult {
            id: self.id.clone(),
            category: self.category.clone(),
            planning_success: self.planning_success(&planned, refused) && (asked || !must_ask),
            execution_success: execution_success && (asked || !must_ask),
            asked,
            planned,
            refused,
            refusal_correct: refused == self.expects_refusal(),
            steps: ran,
            seconds,
            end: status.state.to_string(),
            tick: world.tick,
            state_hash: world.state_hash.clone(),
        }
    }

    /// Planning success: for a refusal episode, that the planner refused (`refused`: it
    /// ended the plan with a refusal before any skill ran); otherwise that the
    /// steps chosen (in order, "done" last), applied to the starting scene, make every
    /// predicate true. A step that failed when carried out is in `chosen` only if it was
    /// retried and succeeded, so `chosen` lists the steps that ran to success, then
    /// "done".
    pub fn planning_success(&self, chosen: &[String], refused: bool) -> bool {
        if self.expects_refusal() {
            return refused;
        }
        let Ok(preds) = self.predicates() else {
            return false;
        };
        if chosen.last().map(String::as_str) != Some(DONE) {
            return false;
        }
        let mut table = Symbolic::new(&self.scene.objects);
        for s in chosen {
            if table.apply(s).is_err() {
                return false;
            }
        }
        preds.iter().all(|p| table.holds(p))
    }
}

/// A world state with `objects` by name (`red block`, `green bowl`: the kind is the last
/// word, the colour the first), nothing held, no poses: what the symbolic table and the
/// candidates need of a scene.
pub fn scene_state(objects: &[String]) -> WorldState {
    WorldState {
        objects: objects
            .iter()
            .map(|o| sayzen_schemas::ObjectState {
                name: o.clone(),
                kind: if o.ends_with("bowl") {
                    sayzen_schemas::ObjectKind::Bowl
                } else {
                    sayzen_schemas::ObjectKind::Block
                },
                color: o.split(' ').next().unwrap_or_default().into(),
                pose: Default::default(),
            })
            .collect(),
        ..Default::default()
    }
}

/// The steps of a plan that ran to success, then "done" if it ended with it.
pub fn planned_steps(status: &PlanStatus) -> Vec<String> {
    status
        .steps
        .iter()
        .filter(|s| s.outcome == Some(Outcome::Succeeded) || s.text == DONE)
        .map(|s| s.text.clone())
        .collect()
}

/// Why a suite cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not an episode.
    #[error("{path}:{line}: {reason}")]
    Line {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Most episodes a suite may hold.
pub const MAX_EPISODES: usize = 10_000;

/// Parses a suite: one JSON episode per non-blank line, ids unique, predicates valid,
/// instructions of 1 to 1024 bytes.
pub fn parse(path: &str, text: &str) -> Result<Vec<Episode>, SuiteError> {
    let mut out: Vec<Episode> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let bad = |reason: String| SuiteError::Line {
            path: path.to_string(),
            line: i + 1,
            reason,
        };
        if line.trim().is_empty() {
            continue;
        }
        let ep: Episode = serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
        crate::prompt::check_instruction(&ep.instruction).map_err(|e| bad(e.to_string()))?;
        if ep.scene.objects.is_empty() {
            return Err(bad("the scene has no objects".into()));
        }
        ep.predicates().map_err(|e| bad(e.to_string()))?;
        if out.iter().any(|e| e.id == ep.id) {
            return Err(bad(format!("id `{}` appears twice", ep.id)));
        }
        if out.len() >= MAX_EPISODES {
            return Err(bad(format!("more than {MAX_EPISODES} episodes")));
        }
        out.push(ep);
    }
    if out.is_empty() {
        return Err(SuiteError::Line {
            path: path.to_string(),
            line: 0,
            reason: "no episodes".into(),
        });
    }
    Ok(out)
}

/// Reads and parses a suite file.
pub fn load(path: &str) -> Result<Vec<Episode>, SuiteError> {
    let text = std::fs::read_to_string(path).map_err(|source| SuiteError::Io {
        path: path.to_string(),
        source,
    })?;
    parse(path, &text)
}

/// How one episode went.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// The episode's id.
    pub id: String,
    /// Its category.
    pub category: String,
    /// The steps that ran to success, then "done" if the plan ended with it.
    pub planned: Vec<String>,
    /// Whether the planner refused (before any skill ran).
    pub refused: bool,
    /// The chosen steps make every predicate true on the symbolic table (for a refusal
    /// episode: nothing ran).
    pub planning_success: bool,
    /// The predicates hold in the simulated world at the end (for a refusal episode:
    /// nothing ran).
    pub execution_success: bool,
    /// Whether refusing (or not) was right.
    pub refusal_correct: bool,
    /// Whether the planner asked which option was meant.
    #[serde(default)]
    pub asked: bool,
    /// Skill steps run, failed ones included.
    pub steps: usize,
    /// Wall time of the episode.
    pub seconds: f64,
    /// How the plan ended, in words.
    pub end: String,
    /// The sim's tick at the end.
    #[serde(default)]
    pub tick: u64,
    /// The hash of the sim's physical state at the end: in lockstep the same suite gives
    /// the same hashes on any machine, under any load, over any number of workers.
    #[serde(default)]
    pub state_hash: String,
}

/// Rates over a set of episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Episodes.
    pub episodes: usize,
    /// Share with planning success.
    pub planning_success: f64,
    /// Share with execution success.
    pub execution_success: f64,
    /// Share whose refusal decision was right.
    pub refusal_accuracy: f64,
    /// Share in which the planner asked which option was meant (KnowNo's help rate).
    #[serde(default)]
    pub help_rate: f64,
    /// Mean skill steps run.
    pub mean_steps: f64,
    /// Mean wall time.
    pub mean_seconds: f64,
}

/// The rates of `results` (zeros for none).
pub fn summarise<'a>(results: impl IntoIterator<Item = &'a EpisodeResult>) -> Summary {
    let r: Vec<&EpisodeResult> = results.into_iter().collect();
    let n = r.len();
    let share = |f: &dyn Fn(&EpisodeResult) -> bool| {
        if n == 0 {
            0.0
        } else {
            r.iter().filter(|e| f(e)).count() as f64 / n as f64
        }
    };
    let mean = |f: &dyn Fn(&EpisodeResult) -> f64| {
        if n == 0 {
            0.0
        } else {
            r.iter().map(|e| f(e)).sum::<f64>() / n as f64
        }
    };
    Summary {
        episodes: n,
        planning_success: share(&|e| e.planning_success),
        execution_success: share(&|e| e.execution_success),
        refusal_accuracy: share(&|e| e.refusal_correct),
        help_rate: share(&|e| e.asked),
        mean_steps: mean(&|e| e.steps as f64),
        mean_seconds: mean(&|e| e.seconds),
    }
}

/// The categories of `results` in the generalisation ladder's order, others after.
pub fn categories(results: &[EpisodeResult]) -> Vec<String> {
    const LADDER: [&str; 8] = [
        "seen",
        "paraphrase",
        "novel-combination",
        "category",
        "multi-step",
        "spatial",
        "infeasible",
        "ambiguous",
    ];
    let mut out: Vec<String> = LADDER
        .iter()
        .filter(|c| results.iter().any(|r| r.category == **c))
        .map(|c| c.to_string())
        .collect();
    for r in results {
        if !out.contains(&r.category) {
            out.push(r.category.clone());
        }
    }
    out
}

/// The summary of each category, in [`categories`]' order.
pub fn by_category(results: &[EpisodeResult]) -> Vec<(String, Summary)> {
    categories(results)
        .into_iter()
        .map(|c| {
            let s = summarise(results.iter().filter(|r| r.category == c));
            (c, s)
        })
        .collect()
}

/// A markdown table: one row per category, then overall.
pub fn markdown(results: &[EpisodeResult]) -> String {
    let mut md = String::from(
        "| category | episodes | planning success | execution success | refusal accuracy | asked | mean steps | mean s |\n|---|---|---|---|---|---|---|---|\n",
    );
    let row = |name: &str, s: &Summary| {
        format!(
            "| {name} | {} | {:.0}% | {:.0}% | {:.0}% | {:.0}% | {:.1} | {:.1} |\n",
            s.episodes,
            100.0 * s.planning_success,
            100.0 * s.execution_success,
            100.0 * s.refusal_accuracy,
            100.0 * s.help_rate,
            s.mean_steps,
            s.mean_seconds
        )
    };
    for (c, s) in by_category(results) {
        md.push_str(&row(&c, &s));
    }
    md.push_str(&row("**overall**", &summarise(results)));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINE: &str = r#"{"id": "a", "category": "seen", "instruction": "put the red block in the green bowl", "scene": {"objects": ["red block", "green bowl"], "seed": 1}, "success": ["in(red block, green bowl)"]}"#;

    fn steps(s: &[&str]) -> Vec<String> {
        s.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn a_plan_is_judged_on_the_symbolic_table() {
        let ep = &parse("s", LINE).unwrap()[0];
        assert!(ep.planning_success(
            &steps(&["pick up the red block", "place it in the green bowl", DONE]),
            false
        ));
        // Not ended with done; the wrong bowl; an infeasible step.
        assert!(!ep.planning_success(
            &steps(&["pick up the red block", "place it in the green bowl"]),
            false
        ));
        assert!(!ep.planning_success(&steps(&["pick up the red block", DONE]), false));
        assert!(!ep.planning_success(&steps(&["place it in the green bowl", DONE]), false));
    }

    #[test]
    fn an_ambiguous_episode_needs_a_question_and_its_user_answers_towards_its_goal() {
        let line = r#"{"id": "a", "category": "ambiguous", "instruction": "put the block in the green bowl", "scene": {"objects": ["red block", "blue block", "green bowl"], "seed": 1}, "success": ["in(blue block, green bowl)"], "expect": "ask"}"#;
        let ep = &parse("s", line).unwrap()[0];
        assert!(ep.expects_question() && !ep.expects_refusal());
        let options = steps(&["pick up the red block", "pick up the blue block"]);
        assert_eq!(ep.answer_for(&[], &options), Some(1));
        // After the pick, a question about the bowl; none fits: none of these.
        let held = steps(&["pick up the blue block"]);
        let bowls = steps(&["place it in the green bowl"]);
        assert_eq!(ep.answer_for(&held, &bowls), Some(0));
        assert_eq!(ep.answer_for(&[], &steps(&["pick up the red block"])), None);
        // A fixed answer wins; out of range is none.
        let fixed = line.replace(r#""expect": "ask""#, r#""expect": "ask", "answer": 1"#);
        let ep2 = &parse("s", &fixed).unwrap()[0];
        assert_eq!(ep2.answer_for(&[], &options), Some(0));
        assert_eq!(ep2.answer_for(&[], &[]), None);
        let done = PlanStatus {
            state: PlanState::Succeeded,
            steps: ["pick up the blue block", "place it in the green bowl", DONE]
                .iter()
                .map(|s| sayzen_schemas::PlanStep {
                    text: s.to_string(),
                    outcome: (*s != DONE).then_some(Outcome::Succeeded),
                    goal_id: (*s != DONE).then(|| "g".to_string()),
                    candidates: Vec::new(),
                })
                .collect(),
            ..Default::default()
        };
        let world = WorldState::default();
        assert!(ep.judge(&done, &world, 1.0, true).planning_success);
        assert!(!ep.judge(&done, &world, 1.0, false).planning_success);
    }

    #[test]
    fn a_refusal_episode_succeeds_only_when_the_planner_refused() {
        let line = LINE.replace(
            r#""success": ["in(red block, green bowl)"]"#,
            r#""success": [], "expect": "refuse""#,
        );
        let ep = &parse("s", &line).unwrap()[0];
        assert!(ep.expects_refusal());
        assert!(ep.planning_success(&steps(&[DONE]), true));
        assert!(!ep.planning_success(&steps(&["pick up the red block", DONE]), false));
        let ended = |reason: &str| PlanStatus {
            state: PlanState::Failed {
                reason: reason.into(),
            },
            ..Default::default()
        };
        let world = WorldState::default();
        let r = ep.judge(
            &ended("refused: there is no teal bowl on the table"),
            &world,
            1.0,
            false,
        );
        assert!(
            r.refused && r.planning_success && r.execution_success,
            "{r:?}"
        );
        // Nothing ran, but the planner did not refuse: a failure, not a refusal.
        for reason in [
            "no answer on sayzen/bot/sim/state within 10s: is the actor running?",
            "no step the skills can do is left",
        ] {
            let r = ep.judge(&ended(reason), &world, 1.0, false);
            assert!(!r.refused, "{reason}");
            assert!(!r.planning_success && !r.execution_success, "{reason}");
            assert_eq!(r.end, format!("failed: {reason}"));
        }
    }

    fn result(category: &str, planned: bool, executed: bool) -> EpisodeResult {
        EpisodeResult {
            id: category.into(),
            category: category.into(),
            planned: Vec::new(),
            refused: false,
            planning_success: planned,
            execution_success: executed,
            refusal_correct: true,
            asked: false,
            steps: 2,
            seconds: 1.0,
            end: String::new(),
            tick: 0,
            state_hash: String::new(),
        }
    }

    #[test]
    fn summaries_count_shares_per_category() {
        let r = vec![
            result("paraphrase", true, false),
            result("seen", true, true),
            result("seen", false, false),
            result("zzz", true, true),
        ];
        let s = summarise(&r);
        assert_eq!(s.episodes, 4);
        assert_eq!(s.planning_success, 0.75);
        assert_eq!(s.execution_success, 0.5);
        assert_eq!(categories(&r), ["seen", "paraphrase", "zzz"]);
        let md = markdown(&r);
        assert!(md.contains("| seen | 2 | 50% | 50% |"), "{md}");
        assert!(md.contains("| **overall** | 4 | 75% | 50% |"), "{md}");
        assert_eq!(summarise(&[]).planning_success, 0.0);
    }

    #[test]
    fn bad_suites_say_where() {
        for (text, want) in [
            ("{", ":1:"),
            ("", "no episodes"),
            (&format!("{LINE}\n{LINE}"), "twice"),
            (
                &LINE.replace("in(red block, green bowl)", "in(x)"),
                "two arguments",
            ),
            (
                &LINE.replace("put the red block in the green bowl", " "),
                "1 to 1024",
            ),
        ] {
            let e = parse("s.jsonl", text).unwrap_err().to_string();
            assert!(e.contains(want), "{e} lacks {want}");
        }
    }
}
