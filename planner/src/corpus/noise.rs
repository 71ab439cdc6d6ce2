//! How people write what they say: either spelling (colour / color, grey / gray,
//! centre / center), sentence case or shouting, punctuation or none, contractions,
//! filler before and after, and now and then a typo. Applied to every generated
//! sentence after its construction; the fillers are split like every lexicon list.
//!
//! A typo never touches a colour word, an object's noun or a number: the gold plan must
//! still be what the sentence asks for.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::lexicon::part;
use super::Split;

/// Said before a request.
pub const OPENERS: &[&str] = &[
    "um, ",
    "okay, ",
    "so ",
    "hey robot, ",
    "right, ",
    "alright, ",
    "hmm, ",
    "oh, and ",
    "uh ",
    "ok so ",
    "now, ",
    "robot, ",
    "well, ",
    "listen, ",
    "hi there, ",
    "erm, ",
];

/// Said after a request.
pub const CLOSERS: &[&str] = &[
    ", ok?",
    " for me",
    " if you can",
    ", cheers",
    ", thank you",
    " when you're ready",
    ", thanks a lot",
    " please and thank you",
    ", would you",
    " for me, ok",
    ", if that's alright",
    " as soon as you can",
];

/// Word pairs written both ways: British first.
const SPELLINGS: &[(&str, &str)] = &[
    ("colour", "color"),
    ("grey", "gray"),
    ("centre", "center"),
    ("favourite", "favorite"),
];

/// Contractions people write, long form first.
const CONTRACTIONS: &[(&str, &str)] = &[
    ("that is", "that's"),
    ("it is", "it's"),
    ("i would", "i'd"),
    ("do not", "don't"),
    ("you are", "you're"),
    ("what is", "what's"),
    ("is not", "isn't"),
    ("let us", "let's"),
];

/// Words a typo never touches.
fn protected(word: &str) -> bool {
    let w = word.trim_matches(|c: char| !c.is_alphanumeric());
    let colours = sayzen_schemas::vocab::COLORS.iter().map(|c| c.0);
    w.len() < 4
        || colours.clone().any(|c| w.contains(c))
        || [
            "grey", "block", "bowl", "cube", "brick", "box", "tower", "table",
        ]
        .iter()
        .any(|n| w.contains(n))
        || w.chars().any(|c| c.is_ascii_digit())
        || w.contains('-')
}

/// `text` as a person might type it.
pub fn roughen(text: &str, rng: &mut ChaCha8Rng, split: Split) -> String {
    let mut s = text.to_string();
    // Either spelling, the same through one sentence.
    let american = rng.gen_bool(0.5);
    for (gb, us) in SPELLINGS {
        s = if american {
            s.replace(gb, us)
        } else {
            s.replace(us, gb)
        };
    }
    if rng.gen_bool(0.4) {
        for (long, short) in CONTRACTIONS {
            s = replace_word(&s, long, short);
        }
    }
    if rng.gen_bool(0.08) {
        s = typo(&s, rng);
    }
    if rng.gen_bool(0.2) && !s.contains('?') {
        let o = part(OPENERS, split);
        s = format!("{}{s}", o[rng.gen_range(0..o.len())]);
    }
    let polite = ["thanks", "please", "now", "thank you"];
    if rng.gen_bool(0.15) && !s.ends_with(['?', '.', '!']) && !polite.iter().any(|p| s.ends_with(p))
    {
        let c = part(CLOSERS, split);
        s = format!("{s}{}", c[rng.gen_range(0..c.len())]);
    }
    match rng.gen_range(0..10) {
        0 | 1 if !s.ends_with(['?', '.', '!']) => s.push('.'),
        2 if !s.ends_with(['?', '.', '!']) => s.push('!'),
        _ => {}
    }
    match rng.gen_range(0..20) {
        0..=5 => capitalise(&s),
        6 => s.to_uppercase(),
        _ => s,
    }
}

/// `text` with the whole words `from` written `to`.
fn replace_word(text: &str, from: &str, to: &str) -> String {
    let padded = format!(" {text} ");
    padded
        .replace(&format!(" {from} "), &format!(" {to} "))
        .trim()
        .to_string()
}

/// The first letter in capitals, and "i" as "I".
fn capitalise(text: &str) -> String {
    let mut words: Vec<String> = text
        .split(' ')
        .map(|w| {
            if w == "i" || w.starts_with("i'") {
                let mut c = w.chars();
                c.next().map_or(String::new(), |f| {
                    f.to_uppercase().collect::<String>() + c.as_str()
                })
            } else {
                w.to_string()
            }
        })
        .collect();
    if let Some(first) = words.first_mut() {
        let mut c = first.chars();
        *first = c.next().map_or(String::new(), |f| {
            f.to_uppercase().collect::<String>() + c.as_str()
        });
    }
    words.join(" ")
}

/// One typo in one unprotected word: two letters swapped, one dropped or one doubled.
fn typo(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut words: Vec<String> = text.split(' ').map(str::to_string).collect();
    let free: Vec<usize> = (0..words.len())
        .filter(|&i| !protected(&words[i]))
        .collect();
    let Some(&i) = free.get(rng.gen_range(0..free.len().max(1))) else {
        return text.to_string();
    };
    let mut chars: Vec<char> = words[i].chars().collect();
    let letters: Vec<usize> = (1..chars.len().saturating_sub(1))
        .filter(|&k| chars[k].is_alphabetic() && chars[k + 1].is_alphabetic())
        .collect();
    let Some(&k) = letters.get(rng.gen_range(0..letters.len().max(1))) else {
        return text.to_string();
    };
    match rng.gen_range(0..3) {
        0 => chars.swap(k, k + 1),
        1 => {
            chars.remove(k);
        }
        _ => chars.insert(k, chars[k]),
    }
    words[i] = chars.into_iter().collect();
    words.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_rough_sentence_keeps_its_colours_and_nouns() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let text = "put the block that is the colour of a lemon into the grey bowl";
        let mut spellings = (0, 0);
        for _ in 0..400 {
            let s = roughen(text, &mut rng, Split::Train).to_lowercase();
            assert!(s.contains("block") && s.contains("bowl"), "{s}");
            assert!(s.contains("grey") || s.contains("gray"), "{s}");
            spellings.0 += usize::from(s.contains("colour"));
            spellings.1 += usize::from(s.contains("color") && !s.contains("colour"));
        }
        assert!(spellings.0 > 100 && spellings.1 > 100, "{spellings:?}");
        assert_eq!(typo("the red block", &mut rng), "the red block");
        assert_eq!(capitalise("i'd like it"), "I'd like it");
        assert_eq!(replace_word("that is it", "that is", "that's"), "that's it");
    }
}
