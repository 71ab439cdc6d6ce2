//! The planner's plans on disk, so that a restarted planner still answers for the plans
//! it had: an append-only JSON Lines file of every plan-status change, compacted to one
//! line per plan when the planner starts. A line torn by a crash is skipped.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sayzen_schemas::{PlanState, PlanStatus};

/// The log of one planner.
pub struct PlanLog {
    path: PathBuf,
    file: File,
}

/// Whether a plan has ended.
pub fn ended(s: &PlanState) -> bool {
    matches!(
        s,
        PlanState::Succeeded | PlanState::Failed { .. } | PlanState::Cancelled
    )
}

impl PlanLog {
    /// Opens (or creates) the log at `path` and returns it with the plans it holds, oldest
    /// first, at most `keep` of them. A plan that had not ended when the last planner
    /// stopped is failed with that reason (and the change logged).
    pub fn open(path: &Path, keep: usize) -> Result<(PlanLog, Vec<PlanStatus>)> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let mut plans: BTreeMap<String, PlanStatus> = BTreeMap::new();
        let mut order: Vec<String> = Vec::new();
        let mut torn = 0usize;
        if path.exists() {
            let f = File::open(path).with_context(|| format!("reading {}", path.display()))?;
            for line in BufReader::new(f).split(b'\n') {
                let line = line.with_context(|| format!("reading {}", path.display()))?;
                if line.is_empty() {
                    continue;
                }
                match serde_json::from_slice::<PlanStatus>(&line) {
                    Ok(s) => {
                        if !plans.contains_key(&s.plan_id) {
                            order.push(s.plan_id.clone());
                        }
                        plans.insert(s.plan_id.clone(), s);
                    }
                    Err(_) => torn += 1,
                }
            }
        }
        if torn > 0 {
            tracing::warn!("{}: {torn} unreadable lines skipped", path.display());
        }
        let start = order.len().saturating_sub(keep);
        let mut out: Vec<PlanStatus> = order[start..]
            .iter()
            .filter_map(|id| plans.remove(id))
            .collect();
        for s in out.iter_mut().filter(|s| !ended(&s.state)) {
            s.state = PlanState::Failed {
                reason: format!(
                    "the planner stopped while this plan was {}",
                    match &s.state {
                        PlanState::Accepted => "waiting".to_string(),
                        PlanState::Planning => "planning".to_string(),
                        PlanState::Executing { step } => format!("executing step {}", step + 1),
                        _ => "running".to_string(),
                    }
                ),
            };
        }
        // Compact: one line per plan, written beside and renamed over the old file.
        let tmp = path.with_extension("compacting");
        {
            let mut f = File::create(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
            for s in &out {
                serde_json::to_writer(&mut f, s)?;
                f.write_all(b"\n")?;
            }
            f.sync_all()?;
        }
        std::fs::rename(&tmp, path).with_context(|| format!("replacing {}", path.display()))?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        Ok((
            PlanLog {
                path: path.to_path_buf(),
                file,
            },
            out,
        ))
    }

    /// Appends one status change (written through to the OS, so that a killed planner
    /// loses nothing it had answered with).
    pub fn append(&mut self, s: &PlanStatus) {
        let mut line = match serde_json::to_vec(s) {
            Ok(l) => l,
            Err(e) => return tracing::warn!("plan log: {e}"),
        };
        line.push(b'\n');
        if let Err(e) = self.file.write_all(&line) {
            tracing::warn!("plan log {}: {e}", self.path.display());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(id: &str, state: PlanState) -> PlanStatus {
        PlanStatus {
            plan_id: id.into(),
            instruction: "pick up the red block".into(),
            state,
            ..Default::default()
        }
    }

    #[test]
    fn plans_survive_a_restart_and_running_ones_are_failed() {
        let dir = std::env::temp_dir().join(format!("sayzen-plan-log-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("planner.jsonl");
        {
            let (mut log, old) = PlanLog::open(&path, 10).unwrap();
            assert!(old.is_empty());
            log.append(&status("a", PlanState::Accepted));
            log.append(&status("a", PlanState::Succeeded));
            log.append(&status("b", PlanState::Executing { step: 1 }));
        }
        // A line torn by a crash.
        OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(b"{\"plan_id\": \"c\", \"sta")
            .unwrap();
        let (_, plans) = PlanLog::open(&path, 10).unwrap();
        assert_eq!(plans.len(), 2);
        assert_eq!(plans[0].state, PlanState::Succeeded);
        match &plans[1].state {
            PlanState::Failed { reason } => {
                assert!(reason.contains("executing step 2"), "{reason}")
            }
            s => panic!("{s:?}"),
        }
        // Compacted to one line per plan, and the keep limit holds.
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 2);
        let (_, kept) = PlanLog::open(&path, 1).unwrap();
        assert_eq!(kept.len(), 1);
        assert_eq!(kept[0].plan_id, "b");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
