//! Gold plans: the skill steps that make goal predicates true on the symbolic table, in
//! the order given, each checked by [`Symbolic`] as it applies.

use sayzen_schemas::vocab::{Predicate, Task, DONE};

use crate::symbolic::Symbolic;

/// The steps (then "done") that make `goals` true, in order, from the table of
/// `objects`; `None` when a step cannot apply (an absent object, a goal that undoes
/// another). A goal that already holds costs nothing.
pub fn solve(objects: &[String], goals: &[Predicate]) -> Option<Vec<String>> {
    let mut table = Symbolic::new(objects);
    let mut steps = Vec::new();
    for g in goals {
        if table.holds(g) {
            continue;
        }
        let (block, place) = match g {
            Predicate::Held(b) => (b, None),
            Predicate::In(b, bowl) => (b, Some(Task::PlaceIn(bowl.clone()))),
            Predicate::On(b, under) => (b, Some(Task::PlaceOn(under.clone()))),
            Predicate::At(b, z) => (b, Some(Task::PlaceAt(*z))),
        };
        let mut todo = vec![Task::Pick(block.clone()).text()];
        todo.extend(place.map(|t| t.text()));
        for step in todo {
            table.apply(&step).ok()?;
            steps.push(step);
        }
    }
    if !goals.iter().all(|g| table.holds(g)) {
        return None;
    }
    steps.push(DONE.to_string());
    Some(steps)
}

/// The fewest skill steps that make `goals` true from `table` (a held block counts as
/// picked), over every order of the goals not yet true; `None` when no order works.
pub fn steps_to(table: &Symbolic, goals: &[Predicate]) -> Option<usize> {
    let unmet: Vec<&Predicate> = goals.iter().filter(|g| !table.holds(g)).collect();
    if unmet.is_empty() {
        // A block still held must come down only if a goal says where.
        return Some(0);
    }
    let mut best: Option<usize> = None;
    for order in permutations(unmet.len()) {
        let mut t = table.clone();
        let mut n = 0;
        let ok = order.iter().all(|&i| {
            let g = unmet[i];
            if t.holds(g) {
                return true;
            }
            let (block, place) = match g {
                Predicate::Held(b) => (b, None),
                Predicate::In(b, bowl) => (b, Some(Task::PlaceIn(bowl.clone()))),
                Predicate::On(b, under) => (b, Some(Task::PlaceOn(under.clone()))),
                Predicate::At(b, z) => (b, Some(Task::PlaceAt(*z))),
            };
            let mut todo = Vec::new();
            if t.held() != Some(block.as_str()) {
                todo.push(Task::Pick(block.clone()).text());
            }
            todo.extend(place.map(|p| p.text()));
            todo.iter().all(|s| {
                n += 1;
                t.apply(s).is_ok()
            })
        });
        if ok && goals.iter().all(|g| t.holds(g)) {
            best = Some(best.map_or(n, |b: usize| b.min(n)));
        }
    }
    best
}

/// Which of `candidates` (skill texts or "done") are a right next step towards `goals`
/// from `table`: "done" when every goal holds, a skill step when it applies and leaves
/// one step fewer to go. With no goals (a request that cannot be done) only "done" is.
pub fn right_steps(table: &Symbolic, goals: &[Predicate], candidates: &[String]) -> Vec<bool> {
    let all_hold = goals.iter().all(|g| table.holds(g));
    let now = steps_to(table, goals);
    candidates
        .iter()
        .map(|c| {
            if c == DONE {
                return all_hold;
            }
            if goals.is_empty() || all_hold {
                return false;
            }
            let mut t = table.clone();
            if t.apply(c).is_err() {
                return false;
            }
            matches!((now, steps_to(&t, goals)), (Some(a), Some(b)) if b + 1 == a)
        })
        .collect()
}

/// Every order of `0..n` (n is at most a table's few goals).
fn permutations(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![Vec::new()];
    }
    let mut out = Vec::new();
    for rest in permutations(n - 1) {
        for k in 0..=rest.len() {
            let mut p = rest.clone();
            p.insert(k, n - 1);
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use sayzen_schemas::vocab::Zone;

    fn objects(o: &[&str]) -> Vec<String> {
        o.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn goals_become_steps_that_the_table_accepts() {
        let o = objects(&["red block", "blue block", "green bowl"]);
        let plan = solve(
            &o,
            &[
                Predicate::In("red block".into(), "green bowl".into()),
                Predicate::On("blue block".into(), "red block".into()),
            ],
        )
        .unwrap();
        assert_eq!(
            plan,
            [
                "pick up the red block",
                "place it in the green bowl",
                "pick up the blue block",
                "place it on the red block",
                DONE
            ]
        );
        assert_eq!(
            solve(&o, &[Predicate::At("red block".into(), Zone::Middle)]).unwrap()[1],
            "place it in the middle"
        );
        // An absent bowl; a block held at the end must be the last goal.
        assert!(solve(&o, &[Predicate::In("red block".into(), "pink bowl".into())]).is_none());
        // Either block first into one bowl is right; a block held counts as picked.
        let both = [
            Predicate::In("red block".into(), "green bowl".into()),
            Predicate::In("blue block".into(), "green bowl".into()),
        ];
        let mut table = Symbolic::new(&o);
        let texts = objects(&[
            "pick up the red block",
            "pick up the blue block",
            "place it in the green bowl",
            DONE,
        ]);
        assert_eq!(steps_to(&table, &both), Some(4));
        assert_eq!(
            right_steps(&table, &both, &texts),
            [true, true, false, false]
        );
        table.apply("pick up the blue block").unwrap();
        assert_eq!(
            right_steps(&table, &both, &texts),
            [false, false, true, false]
        );
        assert_eq!(
            right_steps(&table, &[], &texts),
            [false, false, false, true]
        );
        assert!(solve(
            &o,
            &[
                Predicate::Held("red block".into()),
                Predicate::In("blue block".into(), "green bowl".into())
            ]
        )
        .is_none());
    }
}
