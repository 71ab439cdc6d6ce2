"""Compares the step tables (`step_chosen` events on planner/events) of two eval
recordings, step by step in order: the largest |Δ log-prob| over the candidates, whether
the candidates rank alike (by combined score, by log-prob), whether the chosen step is
the same. `python3 scripts/compare_step_tables.py A.mcap B.mcap`."""
import json, sys
from mcap.reader import make_reader

def tables(path):
    out = []
    with open(path, 'rb') as f:
        for _, ch, msg in make_reader(f).iter_messages():
            if not ch.topic.endswith('planner/events'):
                continue
            ev = json.loads(msg.data)
            k = ev.get('kind', {})
            if k.get('event') == 'step_chosen':
                out.append((ev['plan_id'], k['step']))
    return out

a, b = tables(sys.argv[1]), tables(sys.argv[2])
print(len(a), 'and', len(b), 'step tables')
worst = 0.0; rank_score = rank_lp = chosen = 0
for (_, sa), (_, sb) in zip(a, b):
    ca = {c['text']: c for c in sa['candidates']}; cb = {c['text']: c for c in sb['candidates']}
    fin = [t for t in ca if ca[t]['llm_logprob'] > -1e300 and t in cb]
    worst = max([worst] + [abs(ca[t]['llm_logprob'] - cb[t]['llm_logprob']) for t in fin if abs(ca[t]['llm_logprob']) < 1e300])
    order = lambda c, key: [x['text'] for x in sorted(c.values(), key=lambda x: -x[key])]
    rank_score += order(ca, 'score') == order(cb, 'score')
    rank_lp += order(ca, 'llm_logprob') == order(cb, 'llm_logprob')
    chosen += sa['text'] == sb['text']
n = min(len(a), len(b))
print(f'largest |d log-prob| {worst:.4f}; same order by score {rank_score}/{n}, by log-prob {rank_lp}/{n}; same chosen step {chosen}/{n}')
