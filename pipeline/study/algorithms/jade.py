"""JADE: differential evolution with self-adaptive mutation and crossover rates (Zhang and
Sanderson, "JADE: Adaptive Differential Evolution With Optional External Archive", IEEE TEC
13(5), 2009), in the normalised gene space [0, 1]^n.

- Each generation builds one trial vector per individual, "current-to-pbest/1" with binomial
  crossover: v = x_i + F_i (x_pbest - x_i) + F_i (x_r1 - x_r2), where x_pbest is one of the best
  ``p_best`` share of the population and x_r2 may come from the archive of replaced parents.
  Every trial differs from its parent in at least one gene, so every evaluation is new; all
  trials are evaluated as ONE batch, then each replaces its parent when it is no worse
  (one-to-one survivor selection: an elitist algorithm that never loses its best).
- Self-adaptation: F_i ~ Cauchy(mu_F, 0.1), CR_i ~ N(mu_CR, 0.1); the means move towards the
  values that produced successful trials (Lehmer mean for F), so the step adapts to the
  landscape instead of being a fixed operator setting.
- Surrogate screening: once ``screen_start`` points are evaluated, each individual gets
  ``screen`` candidate trials (each with its own F and CR draw) and only the one that a
  quadratic model of log fitness (:mod:`pipeline.study.algorithms.surrogate`, fitted on the
  best evaluations so far) predicts best is evaluated. Candidates are free; evaluations are
  not, so this local model of the elite's neighbourhood steers the budget to where it pays.
- Bounds: a trial gene outside [0, 1] is set half-way between its parent's gene and the bound it
  crossed (the paper's rule): a mean-reverting repair that approaches a bound optimum (Kp = 100)
  geometrically without piling samples on the bound, as clipping does.
- Gene scale: a gene whose lower bound is 0 (K, Kp, Ki, Kd) is searched on a log-like scale
  of ``zero_decades`` decades (:func:`pipeline.study.algorithms.bounds.zero_warp`), as a control
  engineer sweeps a gain: the thesis's best AFSMC gains have Ki1 = 0.03 and Ki2 = 0.05 in
  [0, 10], where a linear scale gives the neighbourhood of 0 no finer steps than that of 10.
- Restart on stagnation: when the population's spread (largest per-gene standard deviation)
  falls below ``restart_spread`` or the best has not improved for ``stall`` generations, every
  individual but the best is drawn again uniformly, and the adaptation restarts.
- Constraints (``fitness.constraints``): every comparison is Deb's rules
  (:mod:`pipeline.study.constraints`): the trial against its parent, the order the p-best
  share is drawn from, the best kept at a restart and the stall count. Without a violation
  (``tell(fitness)``) every point is feasible and the rules reduce to comparing the fitness.
- epsilon-constraint schedule (``constraint_rule = "epsilon"``; Takahama and Sakai,
  "Constrained optimization by the epsilon constrained differential evolution with
  gradient-based mutation and feasible elites", CEC 2006): every comparison above is Deb's rules on
  the violation v where v <= eps(t) counts as 0, so that early on the objective decides among
  the nearly feasible points. eps(0) is the violation at the share ``eps_theta`` of the
  initial population ordered by violation; eps(t) = eps(0) (1 - t / T_c) ^ cp until the
  control generation T_c = ``eps_generations``, then 0, Deb's rules.
- Surrogate under constraints: once some evaluated point is infeasible, the model is fitted on
  a merit that orders the points exactly as Deb's rules do (log fitness of a feasible point;
  above the worst feasible one, log(1 + violation) of an infeasible one), so the screening
  prefers a candidate predicted feasible and good, or, before any feasible point, less
  violating. With every point feasible the merit is the log fitness, the unconstrained model.
  With ``feasible_fit`` = k > 0, once k evaluated points are feasible the model is fitted on
  the feasible points alone (their log fitness): the merit's fit is dominated by the far
  larger violations of the infeasible points and ranks the feasible trials by their
  objective no better than chance, where this one ranks them; it does not model the
  constraint, which Deb's rules in the selection still enforce.
- End of the budget (both off by default): ``popsize_end`` shrinks the population linearly in
  the evaluations spent, from ``popsize`` to ``popsize_end``, removing the worst (L-SHADE:
  Tanabe and Fukunaga, CEC 2014); ``local_evals`` spends the last evaluations on a local
  search around the best point (:mod:`pipeline.study.algorithms.local`). Either makes the core
  record its budget, which the first ``ask`` is given whole.
- The core is :class:`JADE` (``ask``/``tell``); its state is a dict of numpy arrays and Python
  numbers (the generator's state included).
"""

from __future__ import annotations

import numpy as np

from ...errors import UserError
from . import local
from .driver import SettingsAlgorithm, ask_tell_runner, core_generator
from .settings import JADESettings
from .surrogate import fit_log_quadratic, predict

_DEFAULTS = JADESettings()  # the settings of a core or algorithm built without any


def deb_order(f: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Indices of the points best first by Deb's rules: the feasible ones (``v`` <= 0) by
    fitness ``f``, then the infeasible ones by violation ``v``; ties keep their order."""
    infeasible = v > 0
    return np.lexsort((np.where(infeasible, v, f), infeasible))


def no_worse(f_a, v_a, f_b, v_b, strict: bool = False) -> np.ndarray:
    """Elementwise: a is no worse than b by Deb's rules (better, with ``strict``)."""
    feas_a, feas_b = v_a <= 0, v_b <= 0
    cmp = np.less if strict else np.less_equal
    return ((feas_a & ~feas_b) | (feas_a & feas_b & cmp(f_a, f_b))
            | (~feas_a & ~feas_b & cmp(v_a, v_b)))


def deb_merit(f: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A fitness-like merit (> 0) in Deb's order, for the surrogate: ``f`` of a feasible point;
    an infeasible one ``max feasible f x (1 + v)`` (``1 + v`` without a feasible point), so
    that log merit is log f, or log(1 + v) above the worst feasible point."""
    feas = v <= 0
    top = f[feas].max() if feas.any() else 1.0
    return np.where(feas, f, np.maximum(top, 1e-300) * (1.0 + v))


class JADE:
    """Adaptive differential evolution with surrogate screening on [0, 1]^n (module docstring).

    Parameters
    ----------
    n : int — dimension
    seed : int — seeds the one ``numpy.random.Generator`` every draw comes from
    settings : JADESettings
    state : dict, optional — a :attr:`state` to continue from (then ``n`` and ``seed`` are
        ignored)

    Attributes
    ----------
    state : dict — plain, picklable data: population ``x`` (normalised) and fitness ``f``, the
        archive, mu_F and mu_CR, the stall count, every evaluated point (for the surrogate),
        the pending trials of the last ``ask`` and the generator's state
    """

    takes_violation = True  # tell(fitness, violation): Deb's rules (module docstring)

    def __init__(self, n: int, seed: int, settings: JADESettings = _DEFAULTS,
                 state: dict | None = None):
        if settings.popsize < 4:
            raise ValueError(f"JADE needs a population of at least 4, got {settings.popsize}")
        self.settings = settings
        self.zero_decades = settings.zero_decades  # read by the driver (its module docstring)
        self._rng = core_generator(seed, state)
        if state is not None:
            made = state.get("zero_decades", 0.0)  # a state from before the gene scale: linear
            if made != settings.zero_decades:
                raise UserError(f"the checkpoint's JADE run searched a gene scale of {made:g} "
                                f"decades, this JADE {settings.zero_decades:g}: tune again "
                                "without --resume")
            self.state = state
            return
        self.state = {"n": int(n), "zero_decades": settings.zero_decades,
                      "x": None, "f": None, "archive": np.zeros((0, n)),
                      "mu_f": settings.mu_f0, "mu_cr": settings.mu_cr0, "stall": 0,
                      "restarts": 0, "refill": False, "pending": None, "pending_fcr": None,
                      "all_x": np.zeros((0, n)), "all_f": np.zeros(0),
                      "v": None, "all_v": np.zeros(0),
                      "rng": self._rng.bit_generator.state}

    def ask(self, k: int) -> np.ndarray:
        """At most ``k`` new points, shape (m, n) in [0, 1]: the initial population (or, after a
        restart, all but the best again), else one trial per individual."""
        st, s, rng = self.state, self.settings, self._rng
        if st["x"] is None and (s.popsize_end or s.local_evals):
            st["budget"] = int(k)  # the first ask is given the whole budget
        if st["x"] is not None and self._local_due():
            if "local" not in st:
                best = self._best()
                st["local"] = local.start(st["x"], best, st["f"], st.get("v"), s.local_step)
                st["refill"] = False
            u = self._local_trials(min(int(k), s.popsize))
        elif st["x"] is None or st["refill"]:
            want = s.popsize if st["x"] is None else len(st["x"]) - 1
            u = rng.uniform(0.0, 1.0, (min(int(k), want), st["n"]))
        else:
            u = self._trials(min(int(k), len(st["x"])))
        st["pending"], st["rng"] = u, rng.bit_generator.state
        return u

    def _trials(self, m: int) -> np.ndarray:
        """current-to-pbest/1/bin trials for individuals 0 .. m - 1, screened by the surrogate."""
        st, s, rng = self.state, self.settings, self._rng
        x, f, n = st["x"], st["f"], st["n"]
        npop = len(x)
        k = s.screen if len(st["all_f"]) >= s.screen_start else 1
        parent = np.tile(np.arange(m), k)
        size = len(parent)
        cr = np.clip(rng.normal(st["mu_cr"], 0.1, size), 0.0, 1.0)
        fw = np.zeros(size)
        bad = np.ones(size, dtype=bool)
        while bad.any():  # Cauchy(mu_F, 0.1), drawn again where <= 0, truncated at 1
            fw[bad] = np.minimum(1.0, st["mu_f"] + 0.1 * np.tan(
                np.pi * (rng.random(int(bad.sum())) - 0.5)))
            bad = fw <= 0.0
        n_top = max(1, int(round(s.p_best * npop)))
        pbest = self._order(f, self._level(st.get("v")))[rng.integers(n_top, size=size)]
        pool = np.concatenate([x, st["archive"]])
        r1 = rng.integers(npop - 1, size=size)
        r1 += r1 >= parent
        lo, hi = np.minimum(parent, r1), np.maximum(parent, r1)
        r2 = rng.integers(len(pool) - 2, size=size)
        r2 += r2 >= lo
        r2 += r2 >= hi
        xp = x[parent]
        v = xp + fw[:, None] * (x[pbest] - xp) + fw[:, None] * (x[r1] - pool[r2])
        v = np.where(v < 0.0, xp / 2.0, v)
        v = np.where(v > 1.0, (xp + 1.0) / 2.0, v)
        cross = rng.random((size, n)) < cr[:, None]
        cross[np.arange(size), rng.integers(n, size=size)] = True
        trials = np.where(cross, v, xp)
        if k > 1:
            pick = self._screened(trials, k, m)
            trials, fw, cr = trials[pick], fw[pick], cr[pick]
        st["pending_fcr"] = (fw, cr)
        return trials

    def _screened(self, trials: np.ndarray, k: int, m: int) -> np.ndarray:
        """Indices of the ``m`` trials the surrogate predicts best, one of the ``k``
        candidates ``j, j + m, ..., j + (k - 1) m`` each."""
        st, s = self.state, self.settings
        all_x, all_f, all_v = st["all_x"], st["all_f"], st.get("all_v", np.zeros(0))
        all_v = self._level(all_v)
        feasible = all_v <= 0
        if s.feasible_fit and all_v.any() and feasible.sum() >= s.feasible_fit:
            all_x, all_f = all_x[feasible], all_f[feasible]  # the objective's own model
        elif all_v.any():  # some point infeasible: the model of Deb's order
            all_f = deb_merit(all_f, all_v)
        coef = fit_log_quadratic(all_x, all_f, s.fit_points)
        return np.argmin(predict(coef, trials).reshape(k, m), axis=0) * m + np.arange(m)

    def _local_due(self) -> bool:
        """Whether the budget left is the local phase's (``local_evals``)."""
        s, st = self.settings, self.state
        return bool(s.local_evals) and st["budget"] - len(st["all_f"]) <= s.local_evals

    def _local_trials(self, m: int) -> np.ndarray:
        """``m`` samples of the local phase (:mod:`pipeline.study.algorithms.local`), screened
        by the surrogate like the JADE trials."""
        st, s = self.state, self.settings
        k = s.screen if len(st["all_f"]) >= s.screen_start else 1
        u = local.sample(st["local"], self._rng, k * m)
        st["pending_fcr"] = None
        return u[self._screened(u, k, m)] if k > 1 else u

    def _tell_local(self, u: np.ndarray, fit: np.ndarray, viol: np.ndarray | None):
        loc = self.state["local"]
        if viol is None:
            better, b = fit < loc["f"], int(np.argmin(fit))
        else:
            lv = self._level(viol)
            better = no_worse(fit, lv, loc["f"], self._level(np.array([loc["v"]])),
                              strict=True)
            b = int(deb_order(fit, lv)[0])
        local.update(loc, u, better, b if better[b] else None, fit, viol)

    @staticmethod
    def _order(f: np.ndarray, v: np.ndarray | None) -> np.ndarray:
        """The population best first (Deb's rules when it has violations)."""
        return np.argsort(f, kind="stable") if v is None else deb_order(f, v)

    def _best(self) -> int:
        return int(self._order(self.state["f"], self._level(self.state.get("v")))[0])

    def _level(self, v: np.ndarray | None) -> np.ndarray | None:
        """The violations as the comparisons see them: 0 up to the epsilon level, when the
        schedule runs (module docstring); else ``v`` itself."""
        eps = self.state.get("eps")
        return v if eps is None or v is None else np.where(v <= eps, 0.0, v)

    def _schedule(self, gen: int) -> float:
        """eps(gen) of the epsilon-constraint schedule."""
        s = self.settings
        if gen >= s.eps_generations:
            return 0.0
        return self.state["eps0"] * (1.0 - gen / s.eps_generations) ** s.eps_cp

    def tell(self, fitness: np.ndarray, violation: np.ndarray | None = None):
        """Selection and adaptation with the fitness (and the constraint violation, >= 0,
        0 = feasible; None: all feasible) of the last :meth:`ask`'s points."""
        st, rng = self.state, self._rng
        u, st["pending"] = st["pending"], None
        fit = np.asarray(fitness, dtype=float)
        constrained = violation is not None or st.get("v") is not None
        viol = (np.zeros(len(fit)) if violation is None
                else np.asarray(violation, dtype=float))
        st["all_x"] = np.concatenate([st["all_x"], u])
        st["all_f"] = np.concatenate([st["all_f"], fit])
        if constrained:
            st["all_v"] = np.concatenate([st.get("all_v", np.zeros(0)), viol])
        if st["x"] is None:
            st["x"], st["f"] = u.copy(), fit.copy()
            st["v"] = viol.copy() if constrained else None
            if constrained and self.settings.constraint_rule == "epsilon":
                rank = min(len(viol) - 1, int(self.settings.eps_theta * len(viol)))
                st["eps0"] = float(np.sort(viol)[rank])
                st["gen"] = 0
                st["eps"] = self._schedule(0)
        elif "local" in st:
            self._tell_local(u, fit, viol if constrained else None)
        elif st["refill"]:
            best = self._best()
            st["x"] = np.concatenate([st["x"][best:best + 1], u])
            st["f"] = np.concatenate([st["f"][best:best + 1], fit])
            if constrained:
                st["v"] = np.concatenate([st["v"][best:best + 1], viol])
            st["refill"] = False
        else:
            self._select(u, fit, viol if constrained else None)
        st["rng"] = rng.bit_generator.state

    def _select(self, u: np.ndarray, fit: np.ndarray, viol: np.ndarray | None):
        st, s, rng = self.state, self.settings, self._rng
        x, f, v = st["x"], st["f"], st.get("v")
        fw, cr = st["pending_fcr"]
        m = len(fit)
        if v is None:
            best_before = f.min()
            win, better = fit <= f[:m], fit < f[:m]
        else:
            b = self._best()
            lv, lviol = self._level(v), self._level(viol)
            best_before = (f[b], lv[b])
            win = no_worse(fit, lviol, f[:m], lv[:m])
            better = no_worse(fit, lviol, f[:m], lv[:m], strict=True)
        archive = np.concatenate([st["archive"], x[:m][better]])
        if len(archive) > len(x):
            archive = archive[np.sort(rng.choice(len(archive), len(x), replace=False))]
        st["archive"] = archive
        idx = np.flatnonzero(win)
        x[idx], f[idx] = u[idx], fit[idx]
        if v is not None:
            v[idx] = viol[idx]
        if better.any():
            sf, scr = fw[better], cr[better]
            st["mu_cr"] = float((1 - s.c) * st["mu_cr"] + s.c * scr.mean())
            st["mu_f"] = float((1 - s.c) * st["mu_f"] + s.c * (sf ** 2).sum() / sf.sum())
        if v is None:
            improved = f.min() < best_before
        else:
            b = self._best()
            improved = bool(no_worse(f[b], self._level(v)[b], *best_before, strict=True))
        st["stall"] = 0 if improved else st["stall"] + 1
        if s.popsize_end:
            self._reduce()
            x = st["x"]
        if st["stall"] >= s.stall or x.std(axis=0).max() < s.restart_spread:
            st["restarts"] += 1
            st["refill"] = True
            st["mu_f"], st["mu_cr"], st["stall"] = s.mu_f0, s.mu_cr0, 0
            st["archive"] = np.zeros((0, st["n"]))
        if "eps" in st:  # the level the next generation's comparisons use
            st["gen"] += 1
            st["eps"] = self._schedule(st["gen"])

    def _reduce(self):
        """L-SHADE's linear population reduction: keep the best ``popsize + (popsize_end -
        popsize) * spent / budget`` members (the run's rules), the archive no larger."""
        st, s = self.state, self.settings
        spent = len(st["all_f"]) / st["budget"]
        size = int(round(s.popsize + (s.popsize_end - s.popsize) * min(1.0, spent)))
        if size >= len(st["x"]):
            return
        keep = np.sort(self._order(st["f"], self._level(st.get("v")))[:size])
        st["x"], st["f"] = st["x"][keep], st["f"][keep]
        if st.get("v") is not None:
            st["v"] = st["v"][keep]
        if len(st["archive"]) > size:
            pick = self._rng.choice(len(st["archive"]), size, replace=False)
            st["archive"] = st["archive"][np.sort(pick)]


class JADEAlgorithm(SettingsAlgorithm):
    """JADE with its settings (JADESettings) and budget, as an algorithm object of
    :func:`pipeline.study.loop.run_algorithm` (parameters: :class:`SettingsAlgorithm`)."""

    NAME, CORE, DEFAULTS = "jade", JADE, _DEFAULTS


# One run of the algorithm within the experiment's budget: the contract's
# run(exp, controller, seed, fitness, *, run_key, checkpoint, resume, stop_after, progress)
run = ask_tell_runner("jade", JADE)
