"""The fast kernel on the real-robot problem against the thesis path, ns per individual-step.

usage: python docs/research/rr_kernel_bench.py [REPEATS]

Rows, each for AFSMC and SMC, 30 individuals, 1 thread, best of REPEATS:

- ``thesis``: the four thesis scenarios, nominal plant (what ``twmr bench --sections kernel``
  measures), DEFAULT_GAINS;
- ``real_robot``: the 64 fitness scenarios of ``experiments/real_robot.toml`` (16 perturbed
  plants x 4 scenarios; torque limit with clamping anti-windup, band-limited disturbance,
  den_eps = 0.3), once with DEFAULT_GAINS perturbed by 10 % (a converged population) and once
  with random genes inside the experiment's bounds (a first generation).

Each row gives the fast kernel and the reference kernel (``_run`` through ``_batch``) in ns per
individual-step over the scenarios' nominal step counts (a lane that diverges ends early, so a
population with many divergences costs less per nominal step) and the number of runs the fast
kernel left to the reference kernel.
"""

import sys
import time

import numpy as np

from pipeline.config import load_experiment
from pipeline.study.scenarios import fitness_scenarios
from twmr_core import THESIS_SCENARIOS, evaluate_batch, pack_scenarios
from twmr_core.batch import _kernel_inputs, gains_to_kernel, run_fast
from twmr_core.metrics import M_DIVERGED, N_METRICS
from twmr_core.params import DEFAULT_GAINS, RobotParams


def best(fn, repeats):
    t = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def row(name, controller, genes, packed, nominal, options, repeats):
    evaluate_batch(controller, genes[:1], packed, nominal, options, kernel="fast")
    evaluate_batch(controller, genes[:1], packed, nominal, options, kernel="plain")
    steps = genes.shape[0] * int(packed.ns.sum())
    t_f = best(lambda: evaluate_batch(controller, genes, packed, nominal, options,
                                      kernel="fast"), repeats)
    t_p = best(lambda: evaluate_batch(controller, genes, packed, nominal, options,
                                      kernel="plain"), max(1, repeats // 3))
    code, opts, nom = _kernel_inputs(controller, options, nominal)
    g = gains_to_kernel(controller, genes)
    out = np.zeros((g.shape[0], packed.n_scenarios, N_METRICS))
    n_redo = run_fast(code, g, opts.to_array(), opts.membership, nom.to_array(), packed, out)
    div = int(np.sum(out[..., M_DIVERGED] > 0.0))
    print(f"{name:28s} {controller:6s} fast {t_f / steps * 1e9:7.2f} ns  plain "
          f"{t_p / steps * 1e9:7.1f} ns  ratio {t_p / t_f:5.1f}x  fast {t_f * 1e3:8.1f} ms  "
          f"redo {n_redo}  diverged {div} of {out.shape[0] * out.shape[1]}",
          flush=True)


def main(repeats=5):
    exp = load_experiment("experiments/real_robot.toml")
    rr = pack_scenarios(fitness_scenarios(exp), exp.nominal)
    th = pack_scenarios(list(THESIS_SCENARIOS), RobotParams())
    rng = np.random.default_rng(0)
    for c in ("afsmc", "smc"):
        g0 = np.asarray(DEFAULT_GAINS[c], float)
        row("thesis default", c, np.tile(g0, (30, 1)), th, RobotParams(), None, repeats)
        near = np.abs(g0 * (1 + 0.1 * rng.standard_normal((30, g0.size))))
        row("real_robot default+10%", c, near, rr, exp.nominal, exp.options, repeats)
        b = exp.bounds_array(c)
        rand = b[:, 0] + (b[:, 1] - b[:, 0]) * rng.random((30, b.shape[0]))
        row("real_robot random", c, rand, rr, exp.nominal, exp.options, repeats)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
