//! The planner's queryables: `planner/instruct`, `planner/plans/<plan>`,
//! `planner/cancel` and `planner/answer`. Each decodes, asks the book, replies.

use sayzen_planner::book::Cancelled;
use sayzen_planner::plan_loop::check_instruction;
use sayzen_schemas::vocab::PLANNER;
use sayzen_schemas::{
    encode, AnswerRequest, CancelRequest, Header, InstructReply, Instruction, Keys, PlanStatus,
};
use tokio::sync::Notify;
use zenoh::query::Query;

use super::SharedShelf;
use crate::bus::{self, Counters};

pub(super) async fn on_instruct(
    q: &Query,
    shelf: &SharedShelf,
    wake: &Notify,
    counters: &mut Counters,
) {
    let Some(ins) = bus::decode_query::<Instruction>(q, counters).await else {
        return;
    };
    let (text, preds) = match check_instruction(&ins.text, &ins.success) {
        Ok(p) => p,
        Err(e) => {
            let e = e.to_string();
            counters.refused(q.key_expr().as_str(), &e);
            return bus::reply_error(q, "bad_instruction", &e).await;
        }
    };
    let accepted = shelf
        .lock()
        .map_err(|_| "the planner's book is poisoned".to_string())
        .and_then(|mut s| {
            let status = s.book.accept(&text, preds).map_err(|e| e.to_string())?;
            if let Some(log) = s.log.as_mut() {
                log.append(&status);
            }
            Ok(status.plan_id)
        });
    match accepted {
        Ok(plan_id) => {
            wake.notify_one();
            tracing::info!("plan {plan_id}: `{text}`");
            let reply = InstructReply {
                header: Header::new(PLANNER),
                plan_id: Some(plan_id),
                reason: None,
            };
            bus::reply(q, &reply).await;
        }
        Err(e) => bus::reply_error(q, "busy", &e).await,
    }
}

pub(super) async fn on_plans(q: &Query, keys: &Keys, shelf: &SharedShelf, counters: &mut Counters) {
    counters.handled(q.key_expr().as_str());
    let prefix = keys.planner_plan("");
    let want = q
        .key_expr()
        .as_str()
        .strip_prefix(&prefix)
        .unwrap_or("")
        .to_string();
    let found: Vec<PlanStatus> = shelf
        .lock()
        .map(|s| {
            if want.contains('*') {
                s.book.all()
            } else {
                s.book.get(&want).cloned().into_iter().collect()
            }
        })
        .unwrap_or_default();
    if found.is_empty() && !want.contains('*') {
        let why = format!("no plan `{want}`");
        counters.refused(q.key_expr().as_str(), &why);
        return bus::reply_error(q, "unknown_plan", &why).await;
    }
    for s in found {
        if let Err(e) = q.reply(keys.planner_plan(&s.plan_id), encode(&s)).await {
            tracing::warn!("reply plan {}: {e}", s.plan_id);
        }
    }
}

pub(super) async fn on_cancel(q: &Query, shelf: &SharedShelf, counters: &mut Counters) {
    let Some(req) = bus::decode_query::<CancelRequest>(q, counters).await else {
        return;
    };
    let result = shelf
        .lock()
        .map_err(|_| "the planner's book is poisoned".to_string())
        .and_then(
            |mut s| match s.book.cancel(&req.id).map_err(|e| e.to_string())? {
                Cancelled::Running => {
                    if let Some(tx) = &s.running {
                        let _ = tx.send(true);
                    }
                    Ok(())
                }
                Cancelled::Dequeued(status) => {
                    s.put(*status);
                    Ok(())
                }
            },
        );
    match result {
        Ok(()) => bus::reply(q, &req).await,
        Err(e) => {
            counters.refused(q.key_expr().as_str(), &e);
            bus::reply_error(q, "unknown_plan", &e).await
        }
    }
}

/// `planner/answer`: passes an answer to the running plan's question. A plan that is
/// not asking, or an option its question does not have, is an error and changes
/// nothing.
pub(super) async fn on_answer(q: &Query, shelf: &SharedShelf, counters: &mut Counters) {
    let Some(req) = bus::decode_query::<AnswerRequest>(q, counters).await else {
        return;
    };
    let result = shelf
        .lock()
        .map_err(|_| ("internal", "the planner's book is poisoned".to_string()))
        .and_then(|s| {
            let choice = (s.book)
                .answer(&req.plan_id, req.option)
                .map_err(|e| (e.code(), e.to_string()))?;
            match &s.answer {
                Some(tx) if tx.send(choice).is_ok() => Ok(()),
                _ => Err(("not_asking", format!("plan {} is not running", req.plan_id))),
            }
        });
    match result {
        Ok(()) => bus::reply(q, &req).await,
        Err((code, why)) => {
            counters.refused(q.key_expr().as_str(), &why);
            bus::reply_error(q, code, &why).await
        }
    }
}
