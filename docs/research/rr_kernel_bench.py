"""The fast kernel on the real-robot problem against the thesis path, ns per individual-step.

usage: python docs/research/rr_kernel_bench.py [REPEATS]

Run from a checkout (it reads experiments/real_robot.toml); to measure another checkout with
the same .venv, run it from that checkout's folder with PYTHONPATH set to it.

Rows, one thread, best of REPEATS, *thread CPU time* (``time.thread_time``: on a machine that
other jobs load, a wall clock measures the scheduler):

- ``thesis``: the four thesis scenarios, nominal plant, 30 x DEFAULT_GAINS (what
  ``twmr bench --sections kernel`` measures);
- ``real_robot``: the 64 fitness scenarios of ``experiments/real_robot.toml`` (16 perturbed
  plants x 4 scenarios; torque limit with clamping anti-windup, band-limited disturbance,
  den_eps = 0.3), 30 gain sets: DEFAULT_GAINS perturbed by 10 % (``near``, a converged
  population) or random inside the experiment's bounds (``random``, a first generation);
- ``real_robot ... tau_max 1e300``: the same path with a torque limit that never acts (what
  the saturation costs);
- ``reference 1 x 64`` and ``final pick 10 x 256``: the two small batches of every real-robot
  run (the reference gain set on the fitness scenarios; the final pick's 10 candidates on its
  256 draw-scenarios), fast kernel, in ms.

The fast kernel's rows give ns per individual-step over the scenarios' nominal step counts
(a diverged lane ends early) and the reference kernel's (``_run`` through ``_batch``, on 4 of
the 30 gain sets, to keep the row short) in the same unit.
"""

import sys
import time

import numpy as np

from pipeline.config import load_experiment
from pipeline.study.scenarios import fitness_scenarios, pick_scenarios
from twmr_core import THESIS_SCENARIOS, pack_scenarios
from twmr_core.batch import _kernel_inputs, evaluate_batch, gains_to_kernel, run_fast
from twmr_core.metrics import M_DIVERGED, N_METRICS
from twmr_core.params import DEFAULT_GAINS, P_TAU_MAX, RobotParams


def best(fn, repeats):
    t = np.inf
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        t = min(t, time.thread_time() - t0)
    return t


def fast_run(controller, genes, packed, nominal, options):
    code, opts, nom = _kernel_inputs(controller, options, nominal)
    g = gains_to_kernel(controller, genes)
    out = np.zeros((g.shape[0], packed.n_scenarios, N_METRICS))
    args = (code, g, opts.to_array(), opts.membership, nom.to_array(), packed, out)
    run_fast(*args)
    return out, lambda: run_fast(*args)


def row(name, controller, genes, packed, nominal, options, repeats, plain=True):
    out, fn = fast_run(controller, genes, packed, nominal, options)
    steps = genes.shape[0] * int(packed.ns.sum())
    t_f = best(fn, repeats)
    text = f"{name:34s} {controller:6s} fast {t_f / steps * 1e9:6.2f} ns"
    if plain:
        few = genes[:4]
        evaluate_batch(controller, few[:1], packed, nominal, options, kernel="plain")
        t_p = best(lambda: evaluate_batch(controller, few, packed, nominal, options,
                                          kernel="plain"), 1)
        ns_p = t_p / (few.shape[0] * int(packed.ns.sum())) * 1e9
        text += f"  plain {ns_p:6.1f} ns  ratio {ns_p / (t_f / steps * 1e9):5.1f}x"
    div = int(np.sum(out[..., M_DIVERGED] > 0.0))
    print(f"{text}  diverged {div} of {out.shape[0] * out.shape[1]}", flush=True)


def small(name, controller, genes, packed, nominal, options, repeats):
    _, fn = fast_run(controller, genes, packed, nominal, options)
    print(f"{name:34s} {controller:6s} fast {best(fn, repeats) * 1e3:7.1f} ms", flush=True)


def main(repeats=5):
    exp = load_experiment("experiments/real_robot.toml")
    rr = pack_scenarios(fitness_scenarios(exp), exp.nominal)
    loose = pack_scenarios(fitness_scenarios(exp), exp.nominal)
    loose.plants[:, P_TAU_MAX] = 1e300
    pick = pack_scenarios(pick_scenarios(exp), exp.nominal)
    th = pack_scenarios(list(THESIS_SCENARIOS), RobotParams())
    rng = np.random.default_rng(0)
    for c in ("afsmc", "smc", "kanayama"):
        g0 = np.asarray(DEFAULT_GAINS[c], float)
        near = np.abs(g0 * (1 + 0.1 * rng.standard_normal((30, g0.size))))
        b = exp.bounds_array(c)
        rand = b[:, 0] + (b[:, 1] - b[:, 0]) * rng.random((30, b.shape[0]))
        row("thesis", c, np.tile(g0, (30, 1)), th, RobotParams(), None, repeats)
        row("real_robot near", c, near, rr, exp.nominal, exp.options, repeats)
        row("real_robot near, tau_max 1e300", c, near, loose, exp.nominal, exp.options,
            repeats, plain=False)
        row("real_robot random", c, rand, rr, exp.nominal, exp.options, repeats, plain=False)
        small("real_robot reference 1 x 64", c, near[:1], rr, exp.nominal, exp.options,
              repeats)
        small("real_robot final pick 10 x 256", c, near[:10], pick, exp.nominal, exp.options,
              max(1, repeats // 2))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
