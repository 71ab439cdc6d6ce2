//! `sayzen eval --workers N`: the episodes of a suite spread over N sim + skills stacks
//! found over zenoh (each under its own `--robot` name, on any host). This process
//! plans for all of them with one language model; while one stack's step is scored,
//! the others' skills act.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use sayzen_planner::plan_loop::PlanConfig;
use sayzen_planner::suite::{Episode, EpisodeResult};
use sayzen_schemas::vocab::{self, Predicate, SIM, SKILLS};
use sayzen_schemas::{Keys, PlanEvent, PlanEventKind, PlanStatus, SceneSpec, Stamper};
use tokio::sync::watch;
use zenoh::Session;

use super::common::{judge, reset};
use super::exit::usage;
use crate::bus;
use crate::net::{Role, ZenohArgs};
use crate::planner_actor::{run_plan, PlanRequest, SharedScorer};

/// Robots with a live sim and every skill, by name.
pub async fn find_stacks(session: &Session) -> Result<Vec<String>> {
    let tokens = bus::live_tokens(session, "sayzen/*/alive/**", Duration::from_secs(2)).await?;
    let mut actors: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for key in &tokens {
        let parts: Vec<&str> = key.split('/').collect();
        if let ["sayzen", robot, "alive", actor, _] = parts.as_slice() {
            actors
                .entry(robot.to_string())
                .or_default()
                .insert(actor.to_string());
        }
    }
    Ok(actors
        .into_iter()
        .filter(|(_, a)| {
            a.contains(SIM) && SKILLS.iter().all(|s| a.contains(&vocab::skill_actor(s)))
        })
        .map(|(r, _)| r)
        .collect())
}

/// Runs `episodes` on `workers` stacks found over zenoh; results in suite order.
pub async fn run(
    z: &ZenohArgs,
    episodes: &[Episode],
    scene_of: &(dyn Fn(&Episode) -> SceneSpec + Sync),
    scorer: &SharedScorer,
    cfg: &PlanConfig,
    workers: usize,
) -> Result<Vec<EpisodeResult>> {
    let session = z.open(Role::Client).await?;
    let mut robots = find_stacks(&session).await?;
    if robots.len() < workers {
        let _ = session.close().await;
        return Err(usage(format!(
            "--workers {workers}: {} sim + skills stacks found ({}); start more, e.g. `sayzen sim --robot w2` and `sayzen skills --robot w2`",
            robots.len(),
            robots.join(", ")
        )));
    }
    robots.truncate(workers);
    eprintln!("eval on {workers} stacks: {}", robots.join(", "));
    let queue: Arc<Mutex<VecDeque<(usize, Episode, SceneSpec)>>> = Arc::new(Mutex::new(
        episodes
            .iter()
            .enumerate()
            .map(|(i, e)| (i, e.clone(), scene_of(e)))
            .collect(),
    ));
    let mut tasks = tokio::task::JoinSet::new();
    for robot in robots {
        let (session, queue, scorer, cfg) =
            (session.clone(), queue.clone(), scorer.clone(), cfg.clone());
        tasks.spawn(async move {
            let keys = Keys::new(&robot).map_err(anyhow::Error::from)?;
            let mut stamper = Stamper::new(vocab::PLANNER);
            let mut out = Vec::new();
            loop {
                let next = queue.lock().ok().and_then(|mut q| q.pop_front());
                let Some((i, ep, scene)) = next else { break };
                reset(&session, &keys, &scene).await?;
                let success: Vec<Predicate> = ep
                    .success
                    .iter()
                    .map(|p| Predicate::parse(p).map_err(|e| anyhow!("{}: {e}", ep.id)))
                    .collect::<Result<_>>()?;
                let (_tx, cancel) = watch::channel(false);
                let (atx, answers) = tokio::sync::mpsc::unbounded_channel();
                let plan_id = format!("e{robot}-{i}");
                let t = Instant::now();
                let req = PlanRequest {
                    plan_id: &plan_id,
                    instruction: ep.instruction.trim(),
                    success: &success,
                    cancel,
                    answers: Some(answers),
                    stamper: &mut stamper,
                };
                // The user who gave the instruction answers its questions.
                let mut asked = false;
                let mut user = |ev: &PlanEvent| {
                    if let PlanEventKind::Question {
                        history, options, ..
                    } = &ev.kind
                    {
                        asked = true;
                        let _ = atx.send(ep.answer_for(history, options));
                    }
                };
                let status: PlanStatus =
                    run_plan(&session, &keys, &scorer, &cfg, req, &mut |_| {}, &mut user).await?;
                out.push((i, judge(&session, &keys, &ep, &status, t, asked).await?));
            }
            anyhow::Ok(out)
        });
    }
    let mut results = Vec::new();
    while let Some(r) = tasks.join_next().await {
        results.extend(r.map_err(|e| anyhow!("a worker panicked: {e}"))??);
    }
    let _ = session.close().await;
    results.sort_by_key(|(i, _)| *i);
    Ok(results.into_iter().map(|(_, r)| r).collect())
}
