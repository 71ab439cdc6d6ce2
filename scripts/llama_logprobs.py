#!/usr/bin/env python3
"""llama.cpp's log-probability of every token of a text, beside sayzen's.

Runs `target/release/examples/logprobs MODEL TEXT` (sayzen: one causal forward), then
llama.cpp (llama-cpp-python, built as scripts/llama_reference.py says) on the same
tokens, and prints whether the token ids are the same and how far the log-probs are
apart, before and after position 512 (Gemma 3's sliding window).

Reference only: never a dependency of sayzen.
Usage: python3 scripts/llama_logprobs.py MODEL.gguf TEXT_FILE
"""
import json
import math
import os
import subprocess
import sys

import numpy as np
from llama_cpp import Llama


def main():
    model, text_file = sys.argv[1], sys.argv[2]
    exe = os.environ.get("SAYZEN_LOGPROBS", "target/release/examples/logprobs")
    ours = json.loads(subprocess.run([exe, model, text_file], capture_output=True,
                                     text=True, check=True).stdout)
    llm = Llama(model_path=model, n_ctx=4096, n_batch=4096, n_ubatch=4096,
                logits_all=True, verbose=False)
    add_bos = str(llm.metadata.get("tokenizer.ggml.add_bos_token", "false")).lower() == "true"
    text = open(text_file).read()
    ids = llm.tokenize(text.encode(), add_bos=add_bos, special=True)
    print(f"{len(ids)} tokens; ids identical to sayzen's: {ids == ours['tokens']}")
    llm.reset()
    llm.eval(ours["tokens"])
    theirs = [0.0]
    for i in range(1, len(ours["tokens"])):
        x = np.asarray(llm.scores[i - 1], dtype=np.float64)
        m = x.max()
        theirs.append(float(x[ours["tokens"][i]] - m - math.log(np.exp(x - m).sum())))
    d = np.abs(np.asarray(theirs) - np.asarray(ours["logprobs"]))
    for lo, hi in [(0, 512), (512, len(d))]:
        if hi > lo:
            part = d[lo:hi]
            print(f"positions {lo}-{hi - 1}: mean |Δ log-prob| {part.mean():.4f}, "
                  f"largest {part.max():.4f}; summed log-prob sayzen "
                  f"{sum(ours['logprobs'][lo:hi]):.2f}, llama.cpp {sum(theirs[lo:hi]):.2f}")


if __name__ == "__main__":
    main()
