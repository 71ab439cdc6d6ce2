//! The corpus: seeded, split, solvable, and free of the evaluation suites' sentences.

use std::collections::BTreeSet;

use super::*;
use crate::symbolic::Symbolic;
use sayzen_schemas::vocab::Predicate;

fn corpus(seed: u64, examples: usize, split: Split) -> Vec<Example> {
    let cfg = CorpusConfig {
        seed,
        examples,
        split,
    };
    generate(&cfg, &BTreeSet::new())
}

/// The instructions of a suite file of this repository or of `../shared/`, normalised.
fn suite_sentences(path: &str) -> BTreeSet<String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join(path))
        .unwrap_or_else(|e| panic!("{path}: {e} (the suite must be there)"));
    crate::suite::parse(path, &text)
        .expect("a suite")
        .iter()
        .map(|e| normalise(&e.instruction))
        .collect()
}

#[test]
fn the_same_seed_gives_the_same_corpus_and_every_kind_is_there() {
    let a = corpus(3, 700, Split::Train);
    assert_eq!(a.len(), 700);
    assert_eq!(a, corpus(3, 700, Split::Train));
    assert_ne!(a, corpus(4, 700, Split::Train));
    for c in CATEGORIES {
        let n = a.iter().filter(|e| e.category == c).count();
        assert!(n > 40, "{c}: {n}");
    }
    let texts: BTreeSet<String> = a.iter().map(|e| normalise(&e.instruction)).collect();
    assert_eq!(texts.len(), a.len(), "no two alike");
}

#[test]
fn every_gold_plan_applies_and_makes_its_goal_true() {
    for split in [Split::Train, Split::HeldOut] {
        for e in corpus(11, 1400, split) {
            assert_eq!(e.plan.last().map(String::as_str), Some(DONE), "{e:?}");
            let mut table = Symbolic::new(&e.objects);
            for step in &e.plan[..e.plan.len() - 1] {
                table.apply(step).unwrap_or_else(|x| panic!("{e:?}: {x:?}"));
            }
            let way = grammar::CONSTRUCTIONS
                .iter()
                .find(|c| c.name == e.construction)
                .expect("a construction");
            assert!(way.in_split(split) && way.category == e.category, "{e:?}");
            if e.category == "infeasible" {
                assert_eq!(e.plan, [DONE], "{e:?}");
                assert!(e.success.is_empty());
            } else {
                assert!(e.plan.len() >= 2, "{e:?}");
                for p in &e.success {
                    let p = Predicate::parse(p).unwrap();
                    assert!(table.holds(&p), "{e:?}: {p}");
                }
            }
            // As a suite line it reads back as an episode that the plan solves.
            let line = e.suite_line("x", 1).to_string();
            let ep = &crate::suite::parse("corpus", &line).unwrap()[0];
            assert!(
                ep.planning_success(&e.plan, e.category == "infeasible"),
                "{line}"
            );
        }
    }
}

/// A text as compared for held-out words: lower case, American spelling.
fn plain(text: &str) -> String {
    text.to_lowercase()
        .replace("colour", "color")
        .replace("centre", "center")
        .replace("grey", "gray")
}

#[test]
fn held_out_words_and_constructions_never_reach_training() {
    let train = corpus(5, 3000, Split::Train);
    let held = corpus(5, 3000, Split::HeldOut);
    let all = |c: &[Example]| {
        c.iter()
            .map(|e| plain(&e.instruction))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let (train_text, held_text) = (all(&train), all(&held));
    let mut checked = 0;
    let mut held_words: Vec<&str> = Vec::new();
    for (colour, _) in lexicon::THINGS {
        held_words.extend(lexicon::things(colour, Split::HeldOut));
    }
    for zone in ["left", "right", "top", "bottom", "middle"] {
        held_words.extend(lexicon::zone_words(zone, Split::HeldOut));
    }
    for list in [
        impossible::CHORES,
        impossible::SPEECH,
        impossible::TABLE,
        impossible::OBJECT_ACTIONS,
    ] {
        held_words.extend(lexicon::part(list, Split::HeldOut).into_iter().copied());
    }
    for w in held_words {
        // A slot is a block or a bowl of one of the sim's colours.
        let mut fills = vec![plain(w)];
        for slot in ["{block}", "{bowl}"] {
            fills = fills
                .iter()
                .flat_map(|f| {
                    sayzen_schemas::vocab::COLORS.iter().map(move |(c, _)| {
                        f.replacen(slot, &format!("{c} {}", &slot[1..slot.len() - 1]), 1)
                    })
                })
                .collect();
        }
        for f in fills {
            assert!(!train_text.contains(&f), "{f} is held out");
        }
        checked += 1;
    }
    assert!(checked > 80, "{checked}");
    // Words only the held-out constructions say.
    for marker in [
        "but first",
        "before you",
        "block under the",
        "underneath",
        "beneath",
        "warmer",
        "cooler",
    ] {
        assert!(!train_text.contains(marker), "{marker}");
        assert!(held_text.contains(marker), "{marker}");
    }
    // Every construction is said in its split.
    for c in grammar::CONSTRUCTIONS {
        let of = if c.in_split(Split::Train) {
            &train
        } else {
            &held
        };
        assert!(of.iter().any(|e| e.construction == c.name), "{}", c.name);
    }
    // The held-out corpus does use its words.
    assert!(lexicon::things("red", Split::HeldOut).iter().any(|t| {
        let bare = t.strip_prefix("a ").unwrap_or(t);
        held_text.contains(bare)
    }));
    let things: usize = lexicon::THINGS.iter().map(|(_, t)| t.len()).sum();
    assert!(things >= 60, "{things} things");
    let requests = impossible::CHORES.len()
        + impossible::SPEECH.len()
        + impossible::TABLE.len()
        + impossible::OBJECT_ACTIONS.len();
    assert!(requests >= 200, "{requests} requests no skill can do");
}

#[test]
fn an_ambiguous_request_names_a_kind_of_which_the_table_has_several() {
    for e in corpus(9, 1300, Split::Train)
        .into_iter()
        .chain(corpus(9, 1300, Split::HeldOut))
        .filter(|e| e.category == "ambiguous")
    {
        let blocks = e.objects.iter().filter(|o| o.ends_with("block")).count();
        let bowls = e.objects.iter().filter(|o| o.ends_with("bowl")).count();
        assert!(blocks >= 2 || bowls >= 2, "{e:?}");
        let line = e.suite_line("x", 1);
        assert_eq!(line["expect"], "ask", "{line}");
    }
}

#[test]
fn no_sentence_of_the_evaluation_suites_is_generated() {
    let mut exclude = suite_sentences("../shared/suites/dev.jsonl");
    exclude.extend(suite_sentences("suites/tune.jsonl"));
    for split in [Split::Train, Split::HeldOut] {
        let cfg = CorpusConfig {
            seed: 0,
            examples: 5000,
            split,
        };
        let out = generate(&cfg, &exclude);
        assert_eq!(out.len(), 5000);
        for e in &out {
            assert!(
                !exclude.contains(&normalise(&e.instruction)),
                "{}",
                e.instruction
            );
        }
    }
    // Without the list the plainest sentences do come up: the exclusion is what keeps
    // them out.
    let plain = corpus(0, 5000, Split::Train);
    assert!(plain
        .iter()
        .any(|e| exclude.contains(&normalise(&e.instruction))));
}
