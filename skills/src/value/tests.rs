//! The value network: its situations, labels, training and quality measures.

use super::*;

#[test]
fn situations_cover_every_kind_and_the_infeasible_ones_are_so() {
    let phrases = Paraphraser::new();
    for skill in [Skill::Pick, Skill::Place] {
        let mut seen = std::collections::HashSet::new();
        for seed in 0..60 {
            let Some(s) = situation(seed, skill, Colours::Training, &phrases) else {
                continue;
            };
            seen.insert(s.case);
            let state = s.world.state(Header::new("test"));
            match s.case {
                Case::Feasible => {}
                Case::Absent => {
                    let named = match &s.task {
                        Task::Pick(x) | Task::PlaceIn(x) | Task::PlaceOn(x) => x.clone(),
                        Task::PlaceAt(_) => panic!("a zone is never absent"),
                    };
                    assert!(state.objects.iter().all(|o| o.name != named), "{named}");
                }
                Case::Holding => {
                    assert!(state.held.is_some() && state.held.as_deref() != Some(&s.block))
                }
                Case::Covered => assert!(state.objects.iter().any(|o| o.name != s.block
                    && sayzen_sim::predicates::Predicate::On(o.name.clone(), s.block.clone())
                        .holds(&state))),
                Case::NothingHeld => assert!(state.held.is_none()),
                Case::OnHeld => {
                    assert_eq!(state.held.as_deref(), Some(s.block.as_str()));
                    assert_eq!(s.task, Task::PlaceOn(s.block.clone()));
                }
            }
        }
        let want: &[Case] = match skill {
            Skill::Pick => &[Case::Feasible, Case::Absent, Case::Holding, Case::Covered],
            Skill::Place => &[
                Case::Feasible,
                Case::Absent,
                Case::NothingHeld,
                Case::OnHeld,
            ],
        };
        for c in want {
            assert!(
                seen.contains(c),
                "{skill:?}: no {c:?} situation in 60 seeds"
            );
        }
    }
}

#[test]
fn auc_of_perfect_random_and_reversed_scores() {
    let pos = [true, true, false, false];
    assert_eq!(roc_auc(&[0.9, 0.8, 0.2, 0.1], &pos), 1.0);
    assert_eq!(roc_auc(&[0.1, 0.2, 0.8, 0.9], &pos), 0.0);
    assert_eq!(roc_auc(&[0.5, 0.5, 0.5, 0.5], &pos), 0.5);
    assert!(roc_auc(&[0.5], &[true]).is_nan());
}
