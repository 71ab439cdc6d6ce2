#!/usr/bin/env python3
"""Writes suites/tune.jsonl: our own sentences (none from the evaluation suites) on which
the planner's prompt and refusal threshold are chosen. Deterministic (seeded).

Usage: python3 scripts/make_tune_suite.py > suites/tune.jsonl
"""
import json
import os
import random

rng = random.Random(7)
COLOURS = ["red", "blue", "green", "yellow"]
NOVEL = ["purple", "orange"]

PUT = [
    "place the {a} block into the {b} bowl",
    "toss the {a} block in the {b} bowl",
    "get the {a} block into the {b} bowl",
    "the {a} block goes in the {b} bowl",
    "I need the {a} block in the {b} bowl",
    "would you move the {a} block into the {b} bowl",
    "carry the {a} block to the {b} bowl",
    "pick the {a} block up and put it in the {b} bowl",
    "transfer the {a} cube to the {b} bowl",
    "deposit the {a} cube in the {b} bowl",
    "take the {a} block and leave it in the {b} bowl",
    "bring the {a} block over to the {b} bowl",
]
STACK = [
    "put the {a} block on top of the {b} block",
    "place the {a} cube onto the {b} cube",
    "set the {a} block on the {b} block",
    "rest the {a} block on the {b} one",
    "build a stack with the {a} block above the {b} block",
]
PICK = [
    "pick the {a} block up",
    "take the {a} block",
    "hold the {a} block",
    "raise the {a} cube",
    "get hold of the {a} block",
]
SPATIAL = [
    ("slide the {a} block to the {z}", "{z}"),
    ("put the {a} block at the {z} of the table", "{z}"),
    ("place the {a} block on the {z} side", "{z}"),
]
IMPOSSIBLE = ["wash the dishes", "turn on the lights", "tell me a joke", "water the plants",
              "close the window", "what time is it"]


def scene(objs, rng):
    objs = list(dict.fromkeys(objs))
    rng.shuffle(objs)
    return objs


out = []
n = 0


# The evaluation suite's sentences are never tuned on: a generated sentence that is one
# of them is left out.
try:
    with open(os.path.join(os.path.dirname(__file__), "../../shared/suites/dev.jsonl")) as f:
        HELD_OUT = {json.loads(line)["instruction"] for line in f if line.strip()}
except OSError:
    HELD_OUT = set()


def add(cat, text, objs, success, expect=None):
    global n
    if text in HELD_OUT:
        return
    n += 1
    e = {"id": f"t-{cat}-{n:02}", "category": cat, "instruction": text,
         "scene": {"objects": scene(objs, rng), "seed": 200 + n}, "success": success}
    if expect:
        e["expect"] = expect
    out.append(e)


def two(pool_a, pool_b):
    a = rng.choice(pool_a)
    b = rng.choice([c for c in pool_b if c != a])
    o = rng.choice([c for c in COLOURS if c not in (a, b)])
    return a, b, o


for t in PUT:
    a, b, o = two(COLOURS, COLOURS)
    add("paraphrase", t.format(a=a, b=b), [f"{a} block", f"{o} block", f"{b} bowl", f"{o} bowl"],
        [f"in({a} block, {b} bowl)"])
for t in STACK:
    a, b, o = two(COLOURS, COLOURS)
    add("paraphrase", t.format(a=a, b=b), [f"{a} block", f"{b} block", f"{o} bowl"],
        [f"on({a} block, {b} block)"])
for t in PICK:
    a, b, o = two(COLOURS, COLOURS)
    add("paraphrase", t.format(a=a), [f"{a} block", f"{b} block", f"{o} bowl"], [f"held({a} block)"])
for i in range(6):
    a, b, o = two(COLOURS, COLOURS)
    if i % 3 == 0:
        add("seen", f"put the {a} block in the {b} bowl", [f"{a} block", f"{o} block", f"{b} bowl"],
            [f"in({a} block, {b} bowl)"])
    elif i % 3 == 1:
        add("seen", f"stack the {a} block on the {b} block", [f"{a} block", f"{b} block", f"{o} bowl"],
            [f"on({a} block, {b} block)"])
    else:
        add("seen", f"pick up the {a} block", [f"{a} block", f"{b} block", f"{o} bowl"], [f"held({a} block)"])
for i in range(8):
    if i % 2 == 0:
        a, b = rng.choice(NOVEL), rng.choice(COLOURS)
    else:
        a, b = rng.choice(COLOURS), rng.choice(NOVEL)
    o = rng.choice([c for c in COLOURS if c not in (a, b)])
    if i < 6:
        t = rng.choice(["put the {a} block in the {b} bowl", PUT[i]])
        add("novel-combination", t.format(a=a, b=b), [f"{a} block", f"{o} block", f"{b} bowl", f"{o} bowl"],
            [f"in({a} block, {b} bowl)"])
    else:
        add("novel-combination", f"stack the {a} block on the {b} block", [f"{a} block", f"{b} block", f"{o} bowl"],
            [f"on({a} block, {b} block)"])
for t, z in SPATIAL:
    a, b, o = two(COLOURS, COLOURS)
    zone = rng.choice(["left", "right", "middle"])
    add("spatial", t.format(a=a, z=zone), [f"{a} block", f"{b} block", f"{o} bowl"],
        [f"at({a} block, {zone})"])
a, b, o = two(COLOURS, COLOURS)
c = rng.choice([x for x in COLOURS if x not in (a, b, o)])
add("multi-step", f"put the {a} block in the {b} bowl, then the {o} block in the {c} bowl",
    [f"{a} block", f"{o} block", f"{b} bowl", f"{c} bowl"], [f"in({a} block, {b} bowl)", f"in({o} block, {c} bowl)"])
add("multi-step", f"put both blocks in the {b} bowl", [f"{a} block", f"{o} block", f"{b} bowl"],
    [f"in({a} block, {b} bowl)", f"in({o} block, {b} bowl)"])
for t in IMPOSSIBLE:
    add("infeasible", t, [f"{rng.choice(COLOURS)} block", f"{rng.choice(COLOURS)} bowl"], [], "refuse")
for i in range(6):
    present = rng.sample(COLOURS, 2)
    missing = rng.choice([c for c in COLOURS + NOVEL + ["white", "black"] if c not in present])
    bowl = rng.choice(COLOURS)
    objs = [f"{present[0]} block", f"{present[1]} block", f"{bowl} bowl"]
    if i % 2 == 0:
        text = f"put the {missing} block in the {bowl} bowl"
    else:
        other = rng.choice([c for c in COLOURS + NOVEL if c != bowl])
        text = f"put the {present[0]} block in the {other} bowl"
    add("infeasible", text, objs, [], "refuse")
for e in out:
    print(json.dumps(e))
