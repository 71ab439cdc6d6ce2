//! The planner's clients: `instruct`, `status`, `cancel`, and `actors` (who is on the
//! bus).

use std::time::Duration;

use anyhow::Result;
use sayzen_schemas::{PlanEvent, PlanState};

use super::common::{check_predicates, check_text, keys_of, print_event, step_lines};
use super::exit::{unknown_plan_is_usage, usage, EXIT_FAILED, EXIT_OK};
use crate::client;
use crate::net::{Role, ZenohArgs};

/// `sayzen instruct "<instruction>" [--wait]`, or `sayzen instruct --answer PLAN N`.
#[derive(clap::Args, Debug)]
pub struct InstructArgs {
    /// The instruction.
    #[arg(required_unless_present = "answer")]
    instruction: Option<String>,
    /// Answer a plan's question instead: the plan id and the option meant (from 1;
    /// 0 or `none`: none of them, which refuses the plan).
    #[arg(long, num_args = 2, value_names = ["PLAN", "N"], conflicts_with_all = ["instruction", "wait", "success"])]
    answer: Option<Vec<String>>,
    /// A success predicate that must hold at the end (repeatable).
    #[arg(long)]
    success: Vec<String>,
    /// Follow the plan to its end; exit status 0 only if it succeeded.
    #[arg(long)]
    wait: bool,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl InstructArgs {
    /// Sends the instruction; prints the plan id, or follows the plan to its end.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        if let Some(a) = &self.answer {
            return answer(z, a, self.json).await;
        }
        let text = check_text(self.instruction.as_deref().unwrap_or_default())?.to_string();
        check_predicates(&self.success)?;
        let keys = keys_of(z)?;
        let session = z.open(Role::Client).await?;
        let r = async {
            if !self.wait {
                let id = client::instruct(&session, &keys, &text, &self.success).await?;
                if self.json {
                    println!("{}", serde_json::json!({ "plan_id": id }));
                } else {
                    println!("{id}");
                }
                return anyhow::Ok(EXIT_OK);
            }
            let json = self.json;
            let mut print = |ev: &PlanEvent| {
                if !json {
                    print_event(ev)
                }
            };
            let s = client::instruct_and_follow(
                &session,
                &keys,
                &text,
                &self.success,
                &mut print,
                &mut client::Answerer::Elsewhere,
            )
            .await?;
            if self.json {
                println!("{}", serde_json::to_string(&s)?);
            } else {
                println!("plan {}: {}", s.plan_id, s.state);
            }
            Ok(if s.state == PlanState::Succeeded {
                EXIT_OK
            } else {
                EXIT_FAILED
            })
        }
        .await;
        let _ = session.close().await;
        r
    }
}

/// `sayzen instruct --answer PLAN N`: answers plan PLAN's question with option N.
async fn answer(z: &ZenohArgs, a: &[String], json: bool) -> Result<u8> {
    let (plan, n) = match a {
        [p, n] => (p.as_str(), n.as_str()),
        _ => return Err(usage("--answer takes a plan id and an option")),
    };
    sayzen_schemas::keys::check_chunk(plan).map_err(|e| usage(format!("plan id: {e}")))?;
    let option = match n {
        "0" | "none" => None,
        n => match n.parse::<usize>() {
            Ok(k) if k >= 1 => Some(k - 1),
            _ => return Err(usage(format!("option `{n}`: a number from 1, or 0 / none"))),
        },
    };
    let keys = keys_of(z)?;
    let session = z.open(Role::Client).await?;
    // A plan that is not asking, or an option its question lacks: bad input.
    let r = client::answer(&session, &keys, plan, option)
        .await
        .map_err(|e| {
            let s = e.to_string();
            if ["(unknown_plan)", "(not_asking)", "(bad_answer)"]
                .iter()
                .any(|c| s.contains(c))
            {
                usage(s)
            } else {
                e
            }
        });
    let _ = session.close().await;
    r?;
    if json {
        println!(
            "{}",
            serde_json::json!({ "plan_id": plan, "option": option.map(|k| k + 1) })
        );
    } else {
        println!(
            "plan {plan}: answered {}",
            option.map_or("none of these".to_string(), |k| (k + 1).to_string())
        );
    }
    Ok(EXIT_OK)
}

/// `sayzen status [PLAN_ID]`.
#[derive(clap::Args, Debug)]
pub struct StatusArgs {
    /// The plan id (default: all).
    plan: Option<String>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl StatusArgs {
    /// Prints one plan with its steps, or every plan on a line.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let keys = keys_of(z)?;
        if let Some(p) = &self.plan {
            sayzen_schemas::keys::check_chunk(p).map_err(|e| usage(format!("plan id: {e}")))?;
        }
        let session = z.open(Role::Client).await?;
        let r = async {
            let plans = match &self.plan {
                Some(p) => vec![client::status(&session, &keys, p)
                    .await
                    .map_err(unknown_plan_is_usage)?],
                None => client::list(&session, &keys).await?,
            };
            if self.json {
                if self.plan.is_some() {
                    println!("{}", serde_json::to_string(&plans[0])?);
                } else {
                    println!("{}", serde_json::json!({ "plans": plans }));
                }
            } else if plans.is_empty() {
                println!("no plans");
            } else {
                for s in &plans {
                    println!("{}  {}  {}", s.plan_id, s.state, s.instruction);
                    if self.plan.is_some() {
                        for line in step_lines(s) {
                            println!("{line}");
                        }
                    }
                }
            }
            anyhow::Ok(EXIT_OK)
        }
        .await;
        let _ = session.close().await;
        r
    }
}

/// `sayzen cancel PLAN_ID`.
#[derive(clap::Args, Debug)]
pub struct CancelArgs {
    /// The plan id.
    plan: String,
}

impl CancelArgs {
    /// Cancels a waiting or running plan.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let keys = keys_of(z)?;
        sayzen_schemas::keys::check_chunk(&self.plan)
            .map_err(|e| usage(format!("plan id: {e}")))?;
        let session = z.open(Role::Client).await?;
        let r = client::cancel(&session, &keys, &self.plan).await;
        let _ = session.close().await;
        r.map_err(unknown_plan_is_usage)?;
        println!("cancelled {}", self.plan);
        Ok(EXIT_OK)
    }
}

/// `sayzen actors`.
#[derive(clap::Args, Debug)]
pub struct ActorsArgs {
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
}

impl ActorsArgs {
    /// Lists the actors alive on the bus, `<actor>/<session id>` a line.
    pub async fn run(self, z: &ZenohArgs) -> Result<u8> {
        let keys = keys_of(z)?;
        let session = z.open(Role::Client).await?;
        let tokens =
            crate::bus::live_tokens(&session, &keys.alive_all(), Duration::from_secs(2)).await?;
        let mut alive: Vec<String> = tokens
            .iter()
            .filter_map(|k| keys.relative(k))
            .map(|rest| rest.trim_start_matches("alive/").to_string())
            .collect();
        alive.sort();
        if self.json {
            let doc = serde_json::json!({ "actors": alive });
            println!("{}", serde_json::to_string(&doc)?);
        } else {
            for a in &alive {
                println!("{a}");
            }
        }
        let _ = session.close().await;
        Ok(EXIT_OK)
    }
}
