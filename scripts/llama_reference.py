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
  3. times that scoring.

Reference only: never a dependency of sayzen. Build (the default build crashed on this
machine's CPU, AMX):
  CMAKE_ARGS="-DGGML_NATIVE=OFF -DGGML_AVX2=ON -DGGML_FMA=ON -DGGML_F16C=ON -DGGML_AVX512=ON \
    -DGGML_AMX_INT8=OFF -DGGML_AMX_TILE=OFF -DGGML_AMX_BF16=OFF" pip install llama-cpp-python
Usage: python3 scripts/llama_reference.py MODEL.gguf [target/score-candidates.json] [REPS]
"""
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
    ids = llm.tokenize(ref["prompt"].encode(), add_bos=False, special=True)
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


if __name__ == "__main__":
    main()
