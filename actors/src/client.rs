//! Talking to a planner over the bus, from any process: instruct, follow a plan's
//! events to its end, read plans' status, cancel. What `sayzen run`, `eval`,
//! `instruct`, `status` and `cancel` use.

use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use sayzen_schemas::{
    decode, AnswerRequest, CancelRequest, Header, InstructReply, Instruction, Keys, PlanEvent,
    PlanEventKind, PlanStatus,
};
use zenoh::Session;

use crate::bus::{self, ASK};

/// A plan that shows no event for this long is given up on (a skill goal times out
/// well before).
pub const SILENCE: Duration = Duration::from_secs(300);

/// Sends an instruction; returns the plan id the planner gave it.
pub async fn instruct(
    session: &Session,
    keys: &Keys,
    text: &str,
    success: &[String],
) -> Result<String> {
    let ins = Instruction {
        header: Header::new("cli"),
        text: text.to_string(),
        success: success.to_vec(),
    };
    let reply: InstructReply = bus::request(session, &keys.planner_instruct(), &ins, ASK).await?;
    match (reply.plan_id, reply.reason) {
        (Some(id), _) => Ok(id),
        (None, reason) => bail!(
            "the planner refused the instruction: {}",
            reason.unwrap_or_default()
        ),
    }
}

/// Answers a question from its planned steps and options: the option meant (0-based),
/// or `None` for none of them.
pub type AnswerFn<'a> = Box<dyn FnMut(&[String], &[String]) -> Option<usize> + Send + 'a>;

/// Who answers a plan's question while it is followed.
pub enum Answerer<'a> {
    /// Nobody here: the plan waits for `sayzen instruct --answer` from elsewhere.
    Elsewhere,
    /// The person at this terminal (stdin), or, with no terminal, nobody: the plan is
    /// refused with its question in the reason.
    Terminal,
    /// A function of the question's planned steps and options: the option meant
    /// (0-based), or `None` for none of them.
    With(AnswerFn<'a>),
}

/// Reads an answer to `options` from the terminal: a number from 1, or nothing / 0 /
/// `none` for none of them. With no terminal, none of them.
async fn ask_terminal(options: &[String]) -> Option<usize> {
    use std::io::IsTerminal;
    if !std::io::stdin().is_terminal() {
        eprintln!("no terminal to ask on: the plan is refused");
        return None;
    }
    let n = options.len();
    tokio::task::spawn_blocking(move || loop {
        eprint!("answer 1–{n} (0: none of these): ");
        let mut line = String::new();
        if std::io::stdin().read_line(&mut line).ok()? == 0 {
            return None;
        }
        match line.trim() {
            "" | "0" | "none" => return None,
            s => match s.parse::<usize>() {
                Ok(k) if (1..=n).contains(&k) => return Some(k - 1),
                _ => eprintln!("`{s}` is not one of 1–{n}"),
            },
        }
    })
    .await
    .ok()
    .flatten()
}

/// Answers plan `plan_id`'s question: option `option` (0-based), or `None` for none of
/// them.
pub async fn answer(
    session: &Session,
    keys: &Keys,
    plan_id: &str,
    option: Option<usize>,
) -> Result<()> {
    let req = AnswerRequest {
        header: Header::new("cli"),
        plan_id: plan_id.to_string(),
        option: option.map(|k| k + 1),
    };
    let _: AnswerRequest = bus::request(session, &keys.planner_answer(), &req, ASK).await?;
    Ok(())
}

/// Sends an instruction and follows its events to the plan's end; `on_event` sees each
/// of them, and `answerer` answers its questions. Returns the plan's final status.
pub async fn instruct_and_follow(
    session: &Session,
    keys: &Keys,
    text: &str,
    success: &[String],
    on_event: &mut (dyn FnMut(&PlanEvent) + Send),
    answerer: &mut Answerer<'_>,
) -> Result<PlanStatus> {
    // Subscribe first, so that no event of the plan is missed.
    let events = session
        .declare_subscriber(keys.planner_events())
        .await
        .map_err(anyhow::Error::from_boxed)?;
    let plan_id = instruct(session, keys, text, success).await?;
    loop {
        let sample = tokio::time::timeout(SILENCE, events.recv_async())
            .await
            .map_err(|_| {
                anyhow!(
                    "plan {plan_id}: no event for {} s; is the planner alive?",
                    SILENCE.as_secs()
                )
            })?
            .map_err(anyhow::Error::from_boxed)?;
        let Ok(ev) = decode::<PlanEvent>(sample.key_expr().as_str(), &sample.payload().to_bytes())
        else {
            continue;
        };
        if ev.plan_id != plan_id {
            continue;
        }
        on_event(&ev);
        if let PlanEventKind::Question {
            history, options, ..
        } = &ev.kind
        {
            let choice = match answerer {
                Answerer::Elsewhere => {
                    eprintln!(
                        "plan {plan_id} waits for an answer: sayzen instruct --answer {plan_id} N"
                    );
                    continue;
                }
                Answerer::Terminal => ask_terminal(options).await,
                Answerer::With(f) => f(history, options),
            };
            answer(session, keys, &plan_id, choice).await?;
        }
        if matches!(ev.kind, PlanEventKind::PlanDone { .. }) {
            return status(session, keys, &plan_id).await;
        }
    }
}

/// The status of one plan.
pub async fn status(session: &Session, keys: &Keys, plan_id: &str) -> Result<PlanStatus> {
    bus::get(session, &keys.planner_plan(plan_id), ASK).await
}

/// Every plan the planners on the bus know, in the order they were accepted.
pub async fn list(session: &Session, keys: &Keys) -> Result<Vec<PlanStatus>> {
    bus::get_all(session, &keys.planner_plan("*"), ASK).await
}

/// Cancels a plan (waiting or running).
pub async fn cancel(session: &Session, keys: &Keys, plan_id: &str) -> Result<()> {
    let req = CancelRequest {
        header: Header::new("cli"),
        id: plan_id.to_string(),
    };
    let _: CancelRequest = bus::request(session, &keys.planner_cancel(), &req, ASK).await?;
    Ok(())
}
