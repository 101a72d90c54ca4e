"""Paired kernel benchmark of two checkouts, alternating in one sitting (a shared machine's load
moves both alike).

usage: python docs/research/paired_kernel_bench.py OLD_TREE NEW_TREE [ROUNDS]

Each tree needs its own .venv (``make install`` in it). Each round runs one subprocess per tree
that times ``evaluate_batch`` on 30 random gain vectors x the four thesis scenarios, best of 5,
for every controller and both kernels; the table gives the best over the rounds and new/old.
"""

import json
import subprocess
import sys

CODE = r'''
import json, time
import numpy as np
from twmr_core import DEFAULT_GAINS, THESIS_SCENARIOS, RobotParams, evaluate_batch, pack_scenarios

out = {}
rng = np.random.default_rng(0)
packed = pack_scenarios(list(THESIS_SCENARIOS), RobotParams())
for c in ("afsmc", "smc", "kanayama"):
    g0 = np.array(DEFAULT_GAINS[c])
    g = np.abs(g0 * (1 + 0.1 * rng.standard_normal((30, g0.size))))
    for kernel in ("fast", "plain"):
        evaluate_batch(c, g[:1], packed, kernel=kernel)  # load or compile
        best = np.inf
        for _ in range(5):
            t = time.perf_counter()
            evaluate_batch(c, g, packed, kernel=kernel)
            best = min(best, time.perf_counter() - t)
        out[f"{c}/{kernel}"] = best
print(json.dumps(out))
'''


def main(old: str, new: str, rounds: int = 4) -> None:
    trees = {"old": old, "new": new}
    res = {k: [] for k in trees}
    for _ in range(rounds):
        for name, path in trees.items():
            run = subprocess.run([f"{path}/.venv/bin/python", "-c", CODE], capture_output=True,
                                 text=True, cwd=path)
            if run.returncode:
                sys.exit(f"{path}: {run.stderr[-2000:]}")
            res[name].append(json.loads(run.stdout.strip().splitlines()[-1]))
    print(f"{'row':18s} {'old best ms':>12s} {'new best ms':>12s} {'new/old':>8s}")
    for k in res["old"][0]:
        a = min(x[k] for x in res["old"]) * 1e3
        b = min(x[k] for x in res["new"]) * 1e3
        print(f"{k:18s} {a:12.2f} {b:12.2f} {b / a:8.3f}")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) == 4 else 4)
