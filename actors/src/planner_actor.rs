//! The planner's closed loop over the bus: for each step, read `sim/state` and every
//! skill's `describe`, build the candidates, ask each skill's `affordance`, score the
//! candidates with the language model, let the SayCan state machine choose, send the
//! goal and wait for its result; publish every event on `planner/events`.
//!
//! The logic (candidates, prompt, scoring, selection) lives in `sayzen-planner`; this
//! module only receives, calls and publishes.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Result};
use sayzen_planner::llm::StepScorer;
use sayzen_planner::prompt::{self, Candidate};
use sayzen_planner::select::{
    candidate_inputs, score_table, Command, Event, Plan, SelectConfig, DONE,
};
use sayzen_schemas::{
    encode, AffordanceReply, AffordanceRequest, Header, Keys, Outcome, PlanEvent, PlanEventKind,
    PlanStatus, SkillSpec, WorldState,
};
use zenoh::Session;

use crate::bus;
use crate::cli::send_goal;

/// The skills a planner asks by default.
pub const SKILLS: [&str; 2] = ["pick", "place"];

/// How long a planner waits for one bus answer.
const ASK: Duration = Duration::from_secs(10);

/// Scores every candidate of one step: the language model's log-likelihood (on the
/// blocking pool) and each skill's affordance (over the bus).
async fn score_step(
    session: &Session,
    keys: &Keys,
    scorer: &Arc<Mutex<StepScorer>>,
    instruction: &str,
    history: &[String],
    skills: &[SkillSpec],
    normalise: sayzen_planner::select::Normalise,
) -> Result<(Vec<sayzen_schemas::ScoredCandidate>, Vec<Candidate>)> {
    let state: WorldState = bus::get(session, &keys.sim_state(), ASK).await?;
    let candidates: Vec<Candidate> = prompt::candidates(skills, &state);
    let mut affordance = vec![0.0; candidates.len()];
    for s in skills {
        let idx: Vec<usize> = (0..candidates.len())
            .filter(|&i| candidates[i].skill == s.name)
            .collect();
        if idx.is_empty() {
            continue;
        }
        let req = AffordanceRequest {
            header: Header::new("planner"),
            candidates: idx.iter().map(|&i| candidates[i].text.clone()).collect(),
        };
        let reply: AffordanceReply =
            bus::request(session, &keys.skill_affordance(&s.name), &req, ASK).await?;
        if reply.values.len() != idx.len() {
            return Err(anyhow!(
                "skill {} answered {} affordances for {} candidates",
                s.name,
                reply.values.len(),
                idx.len()
            ));
        }
        for (&i, v) in idx.iter().zip(reply.values) {
            affordance[i] = v;
        }
    }
    let texts: Vec<String> = candidates.iter().map(|c| c.text.clone()).collect();
    let (scorer, instruction, history) = (
        Arc::clone(scorer),
        instruction.to_string(),
        history.to_vec(),
    );
    let (lp, texts) = tokio::task::spawn_blocking(move || {
        let mut s = scorer
            .lock()
            .map_err(|_| anyhow!("the language model lock is poisoned"))?;
        s.step(&instruction, &history, &texts)
            .map_err(|e| anyhow!("{e}"))
            .map(|v| (v, texts))
    })
    .await??;
    let inputs = candidate_inputs(texts, &lp, &affordance);
    Ok((score_table(&inputs, normalise), candidates))
}

/// Runs one plan to its end; `on_event` sees every event (it is also published).
pub async fn run_plan(
    session: &Session,
    keys: &Keys,
    scorer: &Arc<Mutex<StepScorer>>,
    instruction: &str,
    plan_id: &str,
    cfg: SelectConfig,
    on_event: &mut (dyn FnMut(&PlanEvent) + Send),
) -> Result<PlanStatus> {
    let events = session
        .declare_publisher(keys.planner_events())
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let mut skills = Vec::new();
    for s in SKILLS {
        let spec: SkillSpec = bus::get(session, &keys.skill_describe(s), ASK).await?;
        skills.push(spec);
    }
    let mut emit = |kind: PlanEventKind| {
        let ev = PlanEvent {
            header: Header::new("planner"),
            plan_id: plan_id.to_string(),
            kind,
        };
        on_event(&ev);
        encode(&ev)
    };
    let normalise = cfg.normalise;
    let (mut plan, mut cmd) = Plan::new(cfg);
    let mut history: Vec<String> = Vec::new();
    let mut last: Vec<Candidate> = Vec::new();
    loop {
        cmd = match cmd {
            Command::Score => {
                let (table, candidates) = score_step(
                    session,
                    keys,
                    scorer,
                    instruction,
                    &history,
                    &skills,
                    normalise,
                )
                .await?;
                last = candidates;
                plan.handle(Event::Scored(table))?
            }
            Command::Start { index, text } => {
                if let Some(step) = plan.steps().get(index) {
                    let _ = events
                        .put(emit(PlanEventKind::StepChosen { step: step.clone() }))
                        .await;
                }
                let skill = last
                    .iter()
                    .find(|c| c.text == text)
                    .map(|c| c.skill.clone())
                    .ok_or_else(|| anyhow!("no skill runs `{text}`"))?;
                let goal_id = format!("{plan_id}-{index}");
                plan.set_goal(index, &goal_id);
                let _ = events
                    .put(emit(PlanEventKind::StepStarted {
                        index,
                        goal_id: goal_id.clone(),
                    }))
                    .await;
                let outcome = match send_goal(session, keys, &skill, plan_id, index, &text).await {
                    Ok(r) => r.outcome,
                    Err(e) => {
                        tracing::warn!("step {index} `{text}`: {e}");
                        Outcome::Failed
                    }
                };
                let _ = events
                    .put(emit(PlanEventKind::StepFinished { index, outcome }))
                    .await;
                if outcome == Outcome::Succeeded {
                    history.push(text);
                }
                plan.handle(Event::StepFinished(outcome))?
            }
            Command::Finish(state) => {
                if let Some(step) = plan.steps().last().filter(|s| s.text == DONE) {
                    let _ = events
                        .put(emit(PlanEventKind::StepChosen { step: step.clone() }))
                        .await;
                }
                let _ = events
                    .put(emit(PlanEventKind::PlanDone {
                        state: state.clone(),
                    }))
                    .await;
                return Ok(PlanStatus {
                    header: Header::new("planner"),
                    plan_id: plan_id.to_string(),
                    instruction: instruction.to_string(),
                    state,
                    steps: plan.steps().to_vec(),
                });
            }
        };
    }
}
