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
