#!/usr/bin/env python3
"""An independent reference for the planner's language model: llama.cpp (through
llama-cpp-python, built from source) on the same GGUF.

It reads what `cargo run --release -p sayzen-planner --example score -- MODEL.gguf`
wrote (target/score-candidates.json: the prompt, its token ids, the 50 candidates, their
token ids and log-probs as sayzen computed them) and
  1. tokenizes the prompt and every candidate with llama.cpp's tokenizer and compares the
     ids with sayzen's;
  2. scores every candidate the llama.cpp way (the prompt evaluated once, its state saved
     and restored for each candidate) and compares ranking and log-probs;
  3. times that scoring;
  4. times the same work as sayzen's step in one llama.cpp batch: after the kept
     preamble, the step prefix and every candidate's tokens (what llama.cpp would batch
     without a trie), beside sayzen's own step measured in the same run (the score
     example run again with SCORE_KERNEL_ONLY=1: the kernel this CPU runs by default).

Reference only: never a dependency of sayzen. Build (the default build crashed on this
machine's CPU, AMX):
  CMAKE_ARGS="-DGGML_NATIVE=OFF -DGGML_AVX2=ON -DGGML_FMA=ON -DGGML_F16C=ON -DGGML_AVX512=ON \
    -DGGML_AMX_INT8=OFF -DGGML_AMX_TILE=OFF -DGGML_AMX_BF16=OFF" pip install llama-cpp-python
Usage: python3 scripts/llama_reference.py MODEL.gguf [target/score-candidates.json] [REPS]
"""
import os
import re
import subprocess
import json
import math
import statistics
import sys
import time

import numpy as np
from llama_cpp import Llama


def log_softmax(logits):
    x = np.asarray(logits, dtype=np.float64)
    m = x.max()
    return x - m - math.log(np.exp(x - m).sum())


def main():
    model = sys.argv[1]
    path = sys.argv[2] if len(sys.argv) > 2 else "target/score-candidates.json"
    reps = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    ref = json.load(open(path))
    llm = Llama(model_path=model, n_ctx=2048, n_batch=512, logits_all=True, verbose=False)
    # 1. Token ids.
    # A BOS where the model wants one (Gemma 3; SmolLM2 adds none), as sayzen does.
    add_bos = str(llm.metadata.get("tokenizer.ggml.add_bos_token", "false")).lower() == "true"
    ids = llm.tokenize(ref["prompt"].encode(), add_bos=add_bos, special=True)
    same_prompt = ids == ref["prompt_tokens"]
    cand_ids = [llm.tokenize(c.encode(), add_bos=False, special=True) for c in ref["candidates"]]
    same_cands = sum(a == b for a, b in zip(cand_ids, ref["candidate_tokens"]))
    print(f"prompt: {len(ids)} tokens, ids identical to sayzen's: {same_prompt}")
    print(f"candidates: {same_cands}/{len(cand_ids)} with identical ids")
    # 2. and 3. Scores: prompt once, state restored per candidate.
    times, cand_times = [], []
    for _ in range(reps):
        t = time.perf_counter()
        llm.reset()
        llm.eval(ids)
        state = llm.save_state()
        t_prompt = time.perf_counter()
        after_prompt = log_softmax(llm.scores[llm.n_tokens - 1])
        lps = []
        for c in cand_ids:
            llm.load_state(state)
            total = after_prompt[c[0]]
            if len(c) > 1:
                llm.eval(c[:-1])
                for k in range(1, len(c)):
                    total += log_softmax(llm.scores[len(ids) + k - 1])[c[k]]
            lps.append(float(total))
        times.append(time.perf_counter() - t)
        cand_times.append(time.perf_counter() - t_prompt)
    ours = ref["logprobs"]
    diff = max(abs(a - b) for a, b in zip(lps, ours))
    rank_ours = sorted(range(len(ours)), key=lambda i: -ours[i])
    rank_ref = sorted(range(len(lps)), key=lambda i: -lps[i])
    print(f"largest |log-prob difference|: {diff:.3f}")
    print(f"same best candidate: {rank_ours[0] == rank_ref[0]}; "
          f"same top-5 order: {rank_ours[:5] == rank_ref[:5]}; "
          f"same full order: {rank_ours == rank_ref}")
    print(f"llama.cpp, prompt evaluated once, state restored per candidate: "
          f"p50 {statistics.median(times):.3f} s over {reps} with the whole prompt, "
          f"{statistics.median(cand_times):.3f} s for the candidates alone")
    for i in rank_ref[:5]:
        print(f"  {lps[i]:8.3f} (sayzen {ours[i]:8.3f}) {ref['candidates'][i]!r}")
    same_work(llm, model, ref, ids, cand_ids, reps)


def same_work(llm, model, ref, ids, cand_ids, reps):
    """4. The step's work in one llama.cpp batch, then sayzen's step, in this run."""
    n_pre = ref.get("preamble_tokens")
    if n_pre is None:
        print("no preamble_tokens in the JSON (an older score example): same-work timing skipped")
        return
    pre, head = ids[:n_pre], ids[n_pre:]
    batch = head + [t for c in cand_ids for t in c]
    llm.reset()
    llm.eval(pre)
    state = llm.save_state()
    times = []
    for _ in range(reps):
        llm.load_state(state)
        t = time.perf_counter()
        llm.eval(batch)
        times.append(time.perf_counter() - t)
    theirs = statistics.median(times)
    print(f"llama.cpp, the step prefix and every candidate's tokens ({len(batch)}) in one "
          f"batch after the kept {len(pre)}-token preamble: p50 {theirs:.3f} s over {reps}")
    exe = os.environ.get("SAYZEN_SCORE", "target/release/examples/score")
    if not os.path.exists(exe):
        print(f"{exe} not built: `cargo build --release -p sayzen-planner --examples`")
        return
    env = dict(os.environ, SCORE_KERNEL_ONLY="1", SCORE_BATCHED_ONLY="1")
    out = subprocess.run([exe, model, str(max(reps, 5))], env=env, capture_output=True,
                         text=True, check=True).stdout
    m = re.search(r"^batched: p50 ([0-9.]+) s", out, re.M)
    if not m:
        print("no `batched: p50` line from the score example")
        return
    ours = float(m.group(1))
    print(f"sayzen, the same step (prefix and trie in one forward): p50 {ours:.3f} s; "
          f"{theirs / ours:.1f}x llama.cpp's time")


if __name__ == "__main__":
    main()
