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
    "put", "place", "set", "drop", "move", "stick", "pop", "leave", "lay", "transfer", "get",
    "bring", "toss", "plonk", "carry", "slide",
];
/// Verbs that pick a block up.
pub const PICK_VERBS: &[&str] = &[
    "pick up",
    "grab",
    "take",
    "lift",
    "get",
    "hold up",
    "raise",
    "collect",
    "pick",
    "grab hold of",
    "lift up",
    "fetch",
];
/// Verbs that move a block to a side of the table.
pub const MOVE_VERBS: &[&str] = &[
    "move", "push", "slide", "shift", "put", "bring", "carry", "take", "place", "get", "drag",
    "set",
];
/// Nouns for a block.
pub const BLOCK_NOUNS: &[&str] = &["block", "cube", "box", "brick", "piece", "one"];
/// Ways to say "into the bowl".
pub const INTO: &[&str] = &["in", "into", "inside", "down in", "in to", "over into"];
/// Ways to say "on top of the block".
pub const ONTO: &[&str] = &["on", "onto", "on top of", "atop", "on to", "up on"];
/// Verbs that stack.
pub const STACK_VERBS: &[&str] = &["stack", "balance", "rest", "pile", "sit", "perch"];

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
    "could you please {}",
    "i need you to {}",
    "do me a favour and {}",
    "can you {} for me?",
    "let's {}",
    "i want you to {}",
    "just {}",
    "{} if you would",
];

/// A block by a thing of its colour: `{n}` the noun, `{t}` the thing.
pub const THING_FRAMES: &[&str] = &[
    "the {n} the colour of {t}",
    "the {n} coloured like {t}",
    "the {n} that is the same colour as {t}",
    "the {n} whose colour is that of {t}",
    "the {n} that is the colour of {t}",
    "the {n} with the colour of {t}",
    "the {n} that matches the colour of {t}",
    "the {n} that looks like {t}",
];
/// A block by an adjective of colour (held out with its construction).
pub const ADJECTIVE_FRAMES: &[&str] = &[
    "the {t}-coloured {n}",
    "the {t} coloured {n}",
    "the {t}-colour {n}",
];
/// A block as the only one of a warm or cool colour: `{w}` the word.
pub const GROUP_FRAMES: &[&str] = &[
    "the {w}-coloured {n}",
    "the {n} in a {w} colour",
    "the only {w} {n}",
    "the {n} with the {w} colour",
    "the {n} that is a {w} colour",
];
/// A description several blocks fit (the ambiguous "warm block" beside two).
pub const WHICH_GROUP_FRAMES: &[&str] = &["the {w} {n}", "the {w}-coloured {n}", "a {w} {n}"];
/// Of two blocks, the warmer or the cooler (held out with its construction).
pub const COMPARISON_FRAMES: &[&str] = &[
    "the {w} of the two",
    "the {w} {n}",
    "whichever {n} is {w}",
    "the {n} that is {w} than the other",
];
/// Of two blocks, the one not of colour `{c}`.
pub const NEGATION_FRAMES: &[&str] = &[
    "the {n} that isn't {c}",
    "the {n} that is not {c}",
    "the non-{c} {n}",
    "the {n} which is not the {c} one",
    "the other {n}, not the {c} one",
];
/// A block by the bowl of its colour.
pub const MATCH_FRAMES: &[&str] = &[
    "the {n} that matches the {c} bowl",
    "the {n} the same colour as the {c} bowl",
    "the {n} of the {c} bowl's colour",
    "the {n} coloured like the {c} bowl",
];
/// A bowl by a thing of its colour.
pub const BOWL_FRAMES: &[&str] = &[
    "the bowl the colour of {t}",
    "the bowl coloured like {t}",
    "the bowl that looks like {t}",
    "the bowl with the colour of {t}",
    "the bowl that is the colour of {t}",
];
/// A place asked for as a state: `{x}` the block, `{in}`, `{y}` the bowl.
pub const GOAL_STATE_FRAMES: &[&str] = &[
    "i want {x} {in} {y}",
    "i'd like {x} to end up {in} {y}",
    "{x} should go {in} {y}",
    "make sure {x} ends up {in} {y}",
    "can {x} go {in} {y}?",
    "{x} belongs {in} {y}",
];
/// The place first (held out with its construction): `{v}` the verb.
pub const FRONTED_FRAMES: &[&str] = &[
    "{in} {y}, {v} {x}",
    "{x}: {v} it {in} {y}",
    "{y} needs {x} {in} it",
    "{x}, {v} that {in} {y}",
    "{in} {y} with {x}",
];
/// Both blocks of a table of two.
pub const BOTH: &[&str] = &[
    "both blocks",
    "the two blocks",
    "both of the blocks",
    "each of the two blocks",
    "both cubes",
    "the pair of blocks",
];
/// Every block of a table of three or four.
pub const ALL: &[&str] = &[
    "all the blocks",
    "every block",
    "each block",
    "all of the blocks",
    "all the cubes",
    "every single block",
    "the blocks",
    "everything",
];
/// Every block but `{x}`.
pub const ALL_BUT: &[&str] = &[
    "all the blocks except the {x} one",
    "every block but the {x} one",
    "all the blocks apart from the {x} block",
    "everything except the {x} block",
    "all but the {x} block",
];
/// Every block into the bowl of its colour.
pub const OWN_COLOUR: &[&str] = &[
    "put each block in the bowl of its own colour",
    "put every block into the bowl that matches it",
    "put the blocks in the bowls of the same colour",
    "put each block with the bowl of its colour",
    "sort the blocks into the bowls by colour",
    "match each block with its bowl",
    "put every block in the same-coloured bowl",
    "put each block into its matching bowl",
    "sort the blocks by colour into the bowls",
    "place every block in the bowl of the same colour",
];
/// Two named blocks: `{a}`, `{b}`.
pub const PAIRS: &[&str] = &[
    "the {a} block and the {b} block",
    "both the {a} block and the {b} block",
    "the {a} block as well as the {b} block",
    "the {a} block plus the {b} block",
];
/// Two named blocks under one plural noun (held out with its construction).
pub const PLURAL_PAIRS: &[&str] = &[
    "the {a} and {b} blocks",
    "the {a} and the {b} blocks",
    "both the {a} and the {b} block",
    "the {a} and {b} ones",
];
/// Joins of two requests: `{a}` then `{b}`.
pub const JOINS: &[&str] = &[
    "{a} and {b}",
    "{a}, then {b}",
    "first {a}, then {b}",
    "{a}; after that, {b}",
    "{a} and then {b}",
    "{a}, and afterwards {b}",
    "{a}. then {b}",
    "{a}, next {b}",
];
/// Two requests told with the later one first (held out with its construction).
pub const JOINS_BACKWARDS: &[&str] = &[
    "{b}, but first {a}",
    "before you {b}, {a}",
    "{b} after you {a}",
    "{b}, but {a} before that",
];
/// A side of the table first (held out with its construction): `{w}`, `{v}`, `{x}`.
pub const ZONE_FRONTED: &[&str] = &[
    "{w}, {v} {x}",
    "{w} with {x}",
    "{x}, {v} it {w}",
    "i want {x} {w}",
];
/// "the red block goes to the left side": `{x}`, `{w}`.
pub const ZONE_GOES: &[&str] = &[
    "{x} goes {w}",
    "{x} should be {w}",
    "have {x} sit {w}",
    "get {x} {w}",
];
/// Two blocks stacked: `{v}` the verb, `{o}` onto, `{a}` on `{b}`.
pub const STACK_FRAMES: &[&str] = &[
    "{v} the {a} {na} {o} the {b} {nb}",
    "build a tower with the {a} {na} {o} the {b} {nb}",
    "set the {a} {na} down {o} the {b} {nb}",
    "{v} the {a} one {o} the {b} {nb}",
    "put the {a} {na} {o} the {b} {nb}",
    "place the {a} {na} {o} the {b} {nb}",
];
/// A tower of three told as steps: `{b}` at the bottom, `{a}` on it, `{c}` on top.
pub const TOWER_STEPS: &[&str] = &[
    "build a tower: the {a} block on the {b} block, then the {c} block on top",
    "stack the {a} block on the {b} block and then the {c} block on the {a} block",
    "pile the {a} block onto the {b} block, then put the {c} block on the {a} block",
    "put the {a} block on the {b} block, and then put the {c} block on top of it",
];
/// A tower of three listed from the bottom up.
pub const TOWER_BOTTOM_UP: &[&str] = &[
    "make a tower of three with the {b} block at the bottom, the {a} block next and the {c} block on top",
    "build a tower from the bottom up: {b}, {a}, {c}",
    "stack them with {b} at the bottom, then {a}, then {c} on top",
    "start a tower with the {b} block, add the {a} block, and finish with the {c} block",
    "a tower: {b} first, {a} on that, {c} last",
];
/// A tower of three listed from the top down (held out with its construction).
pub const TOWER_TOP_DOWN: &[&str] = &[
    "build a tower with the {c} block on top of the {a} block on top of the {b} block",
    "make a tower: {c} on top, {a} in the middle, {b} at the bottom",
    "stack the blocks so that {c} is on top, then {a}, and {b} is at the bottom",
    "the {c} block on the {a} block on the {b} block, as a tower",
];
/// `{b}` under `{a}`: `{a}` goes onto `{b}` (held out with its construction).
pub const UNDER_FRAMES: &[&str] = &[
    "put the {b} block under the {a} block",
    "have the {b} block underneath the {a} block",
    "the {b} block goes beneath the {a} block",
    "slide the {b} block under the {a} one",
];
/// A block not named: which one is left to choose.
pub const SOME_BLOCK: &[&str] = &[
    "the block",
    "the cube",
    "that block",
    "a block",
    "the brick",
];
/// A bowl not named.
pub const SOME_BOWL: &[&str] = &["the bowl", "that bowl", "a bowl", "the bowl over there"];

/// Each zone and its phrasings (after the verb and its block).
pub const ZONE_WORDS: &[(&str, &[&str])] = &[
    (
        "left",
        &[
            "to the left side",
            "over to the left",
            "on the left of the table",
            "to the left edge",
            "onto the left half",
            "to the left-hand side",
            "leftwards",
            "over on the left",
            "to the left",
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
            "to the right-hand side",
            "rightwards",
            "over on the right",
            "to the right",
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
            "to the far end",
            "away from the robot",
            "to the back edge",
            "to the far edge of the table",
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
            "towards the robot",
            "closer to the robot",
            "to the near edge",
            "to the front edge of the table",
        ],
    ),
    (
        "middle",
        &[
            "to the middle",
            "into the centre of the table",
            "in the middle of the table",
            "right in the middle",
            "to the centre",
            "dead centre",
            "to the very middle",
            "into the middle of the table",
        ],
    ),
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
