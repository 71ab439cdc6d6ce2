//! The corpus generator's words: things of each colour, warm and cool, verbs, polite and
//! terse frames, zone phrasings, joins of several steps, requests no skill can do. Every
//! list is split in two by [`Split`]: the held-out part never reaches training.

use super::Split;

/// Everyday things by the colour they are, our own list (at least 60).
pub const THINGS: &[(&str, &[&str])] = &[
    (
        "red",
        &[
            "a tomato",
            "a strawberry",
            "a ripe cherry",
            "a fire engine",
            "a ruby",
            "a ladybird",
            "a postbox",
            "fresh blood",
            "a chilli pepper",
            "a brick",
        ],
    ),
    (
        "orange",
        &[
            "a carrot",
            "a pumpkin",
            "a tangerine",
            "a traffic cone",
            "a goldfish",
            "an apricot",
            "a marigold",
            "a fox",
        ],
    ),
    (
        "yellow",
        &[
            "a banana",
            "a lemon",
            "a sunflower",
            "butter",
            "a canary",
            "sweetcorn",
            "a daffodil",
            "egg yolk",
            "a school bus",
        ],
    ),
    (
        "green",
        &[
            "a lime",
            "a cucumber",
            "a frog",
            "fresh grass",
            "broccoli",
            "an emerald",
            "a leaf in spring",
            "a pea",
            "a lettuce",
            "moss",
        ],
    ),
    (
        "blue",
        &[
            "a clear sky",
            "the ocean",
            "a sapphire",
            "a blueberry",
            "a forget-me-not",
            "a kingfisher",
            "denim",
            "a glacier",
        ],
    ),
    (
        "purple",
        &[
            "a grape",
            "a plum",
            "an aubergine",
            "lavender",
            "a violet",
            "an amethyst",
            "a beetroot",
        ],
    ),
    (
        "pink",
        &[
            "a flamingo",
            "bubblegum",
            "cherry blossom",
            "a piglet",
            "candy floss",
            "a peony",
            "a grapefruit's flesh",
        ],
    ),
    (
        "gray",
        &[
            "an elephant",
            "a rain cloud",
            "ash",
            "a pebble",
            "concrete",
            "a pigeon",
            "pencil lead",
            "a wolf",
        ],
    ),
];

/// Warm colours.
pub const WARM: &[&str] = &["red", "orange", "yellow", "pink"];
/// Cool colours.
pub const COOL: &[&str] = &["green", "blue", "purple"];

/// Verbs that bring a block somewhere ("{verb} the X in the Y").
pub const PUT_VERBS: &[&str] = &[
    "put", "place", "set", "drop", "move", "stick", "pop", "leave", "lay", "transfer",
];
/// Verbs that pick a block up.
pub const PICK_VERBS: &[&str] = &[
    "pick up", "grab", "take", "lift", "get", "hold up", "raise", "collect",
];
/// Nouns for a block.
pub const BLOCK_NOUNS: &[&str] = &["block", "cube", "box", "brick"];
/// Ways to say "into the bowl".
pub const INTO: &[&str] = &["in", "into", "inside", "down in"];
/// Ways to say "on top of the block".
pub const ONTO: &[&str] = &["on", "onto", "on top of", "atop"];
/// Verbs that stack.
pub const STACK_VERBS: &[&str] = &["stack", "balance", "rest", "pile"];

/// Frames around a request: `{}` is the request.
pub const FRAMES: &[&str] = &[
    "{}",
    "please {}",
    "{} please",
    "could you {}?",
    "can you {}",
    "{}, thanks",
    "i'd like you to {}",
    "would you {}",
    "go ahead and {}",
    "{} now",
    "kindly {}",
    "{}.",
];

/// Each zone and its phrasings (after "to the" / "on the" and the like).
pub const ZONE_WORDS: &[(&str, &[&str])] = &[
    (
        "left",
        &[
            "to the left side",
            "over to the left",
            "on the left of the table",
            "to the left edge",
            "onto the left half",
        ],
    ),
    (
        "right",
        &[
            "to the right side",
            "over to the right",
            "on the right of the table",
            "to the right edge",
            "onto the right half",
        ],
    ),
    (
        "top",
        &[
            "to the far side",
            "to the back of the table",
            "to the top side",
            "to the end away from you",
            "onto the far half",
        ],
    ),
    (
        "bottom",
        &[
            "to the near side",
            "to the front of the table",
            "to the bottom side",
            "to the edge closest to you",
            "onto the near half",
        ],
    ),
    (
        "middle",
        &[
            "to the middle",
            "into the centre of the table",
            "in the middle of the table",
            "to the center",
            "right in the middle",
        ],
    ),
];

/// Joins of two requests: `{a}` then `{b}`.
pub const JOINS: &[&str] = &[
    "{a} and {b}",
    "{a}, then {b}",
    "first {a}, then {b}",
    "{a}; after that, {b}",
    "{a} and then {b}",
    "{a}, and afterwards {b}",
];

/// Requests no skill of a tabletop arm can do.
pub const IMPOSSIBLE: &[&str] = &[
    "fly to the moon",
    "sing me a song",
    "open the window",
    "pour water into the bowl",
    "paint the block blue",
    "turn off the lights",
    "tell me the time",
    "bake a cake",
    "read me the news",
    "walk the dog",
    "throw the table away",
    "juggle three balls",
];

/// The part of `list` a split may use: every fourth entry (from the second) is held out.
pub fn part<T>(list: &[T], split: Split) -> Vec<&T> {
    list.iter()
        .enumerate()
        .filter(|(i, _)| (i % 4 == 1) == (split == Split::HeldOut))
        .map(|(_, x)| x)
        .collect()
}

/// The things of `colour` a split may use.
pub fn things(colour: &str, split: Split) -> Vec<&'static str> {
    THINGS
        .iter()
        .find(|(c, _)| *c == colour)
        .map(|(_, t)| part(t, split).into_iter().copied().collect())
        .unwrap_or_default()
}

/// The phrasings of a zone a split may use.
pub fn zone_words(zone: &str, split: Split) -> Vec<&'static str> {
    ZONE_WORDS
        .iter()
        .find(|(z, _)| *z == zone)
        .map(|(_, w)| part(w, split).into_iter().copied().collect())
        .unwrap_or_default()
}
