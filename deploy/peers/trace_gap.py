"""How far one rewsac SAC trace is from another with the same draws (e.g. `sac_trace --f32` from
the f64 trace), in the measures sb3_sac_lockstep.py prints: per recorded update, the largest
parameter difference over the largest parameter; then the stored transitions' gaps.

usage: $HOME/.cache/rewsac-peers/bin/python deploy/peers/trace_gap.py F64_TRACE_DIR F32_TRACE_DIR
"""
import json
import sys

import numpy as np

from rewsac_layout import mlp_len
from rewsac_trace import relative, values

ref_dir, other_dir = sys.argv[1], sys.argv[2]
meta = json.load(open(f"{ref_dir}/meta.json"))
other_meta = json.load(open(f"{other_dir}/meta.json"))
same = ("task", "steps", "random_steps", "batch_size", "hidden", "record_every")
assert all(meta[k] == other_meta[k] for k in same), "the traces must share task, steps and sizes"
O, A, H = meta["obs_dim"], meta["act_dim"], meta["hidden"]
QLEN, PLEN = 2 * mlp_len(O + A, H, 1), mlp_len(O, H, 2 * A)


ref, other = (values(d, "params", 2 * QLEN + PLEN + 1) for d in (ref_dir, other_dir))
first_update = 1
for k, (r, o) in enumerate(zip(ref, other)):
    updates = min((k + 1) * meta["record_every"], len(values(ref_dir, "stats", 5)))
    print(json.dumps({
        "updates": updates, "critics": relative(o[:QLEN], r[:QLEN]),
        "targets": relative(o[QLEN:2 * QLEN], r[QLEN:2 * QLEN]),
        "policy": relative(o[2 * QLEN:-1], r[2 * QLEN:-1]), "log_alpha": abs(o[-1] - r[-1]),
    }))
width = 2 * O + A + 3
ts, to = values(ref_dir, "steps", width), values(other_dir, "steps", width)
gap = np.max(np.abs(ts - to), axis=1) / np.maximum(np.max(np.abs(ts), axis=1), 1e-300)
first = int(np.argmax(gap > 1e-6)) if np.any(gap > 1e-6) else None
print(json.dumps({"worst_transition_gap": float(gap.max()), "first_step_over_1e-6": first,
                  "gap_at_1k_steps": [float(gap[i:i + 1000].max()) for i in range(0, len(gap), 1000)]}))
