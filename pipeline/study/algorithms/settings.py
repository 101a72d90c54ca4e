"""The settings of the algorithms that have an experiment-file section of their own
(``[cmaes]``, ``[jade]``), one frozen dataclass each.

They live apart from the numerical modules so that the config package can parse and check a
section without importing numpy: :class:`pipeline.study.algorithms.AlgorithmSpec` names the
section and the class, and :func:`pipeline.config.validate._algorithm_settings` reads each
field by its default's type and the bounds of its ``metadata`` (``lo``, ``hi``, ``lo_open``;
``check()``, when a class has one, returns why a combination of values is invalid, or None).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields


def _at_least(lo, default, *, lo_open: bool = False, hi=None):
    """A field of ``default`` with the bounds the config's validation checks."""
    meta = {"lo": lo, "lo_open": lo_open}
    if hi is not None:
        meta["hi"] = hi
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class CMAESSettings:
    """Settings of :class:`pipeline.study.algorithms.cmaes.CMAES` (``[cmaes]``).

    Attributes
    ----------
    popsize : int — lambda, samples per generation; 30 fills the fast kernel's 32-lane block
    sigma0 : float — initial step size in normalised units (the cube has side 1) [-]
    stall : int — generations without an improvement of the generation's best by ``tol_f``
        (relative) that end a restart [-]
    tol_f : float — relative improvement that counts as progress [-]
    tol_x : float — step size (times the largest axis of C) below which a restart ends [-]
    restart_factor : float — population multiplier at each restart (IPOP) [-]
    max_popsize : int — upper limit of the population after restarts [-]
    """

    popsize: int = _at_least(4, 30)
    sigma0: float = _at_least(0.0, 0.3, lo_open=True)
    stall: int = _at_least(1, 10)
    tol_f: float = _at_least(0.0, 1e-4)
    tol_x: float = _at_least(0.0, 1e-6)
    restart_factor: float = _at_least(1.0, 2.0)
    max_popsize: int = _at_least(4, 64)

    def check(self) -> str | None:
        if self.max_popsize < self.popsize:
            return (f"max_popsize must be >= popsize = {self.popsize}, got "
                    f"{self.max_popsize}")
        return None

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class JADESettings:
    """Settings of :class:`pipeline.study.algorithms.jade.JADE` (``[jade]``).

    Attributes
    ----------
    popsize : int — individuals (and trials per generation); 30 fills a 32-lane block
    p_best : float — share of the population x_pbest is drawn from [-]
    c : float — learning rate of mu_F and mu_CR [-]
    mu_f0, mu_cr0 : float — initial mean of F and CR [-]
    stall : int — generations without improvement of the best that trigger a restart [-]
    restart_spread : float — population spread (normalised units) that triggers a restart [-]
    screen : int — candidate trials per individual ranked by the surrogate (1: no screening)
    screen_start : int — evaluations before the surrogate is used (it needs about as many
        points as its 78 coefficients in 11 dimensions) [-]
    fit_points : int — the surrogate is fitted on the best max(fit_points, N / 2) of the N
        evaluations so far [-]
    zero_decades : float — the log-like scale of the genes with lower bound 0, in decades (0:
        linear) [-]
    constraint_rule : {'deb', 'epsilon'} — how two points compare under
        ``fitness.constraints``: Deb's rules, or the epsilon-constraint schedule (a violation
        up to eps(t) counts as feasible; without constraints the key changes nothing)
    eps_theta : float — eps(0) is the violation of the point at this share of the initial
        population ordered by violation [-]
    eps_generations : int — the control generation T_c: eps(t) = eps(0) (1 - t / T_c) ^ cp
        before it, 0 from it on [generations]
    eps_cp : float — the exponent cp of the schedule [-]
    popsize_end : int — the population at the end of the budget: it shrinks linearly in the
        evaluations spent from ``popsize`` to ``popsize_end``, the worst removed (L-SHADE's
        reduction); 0 keeps ``popsize`` throughout
    local_evals : int — the last ``local_evals`` evaluations of the budget are a local search
        around the best point (:mod:`pipeline.study.algorithms.local`); 0: none [evaluations]
    local_step : float — its first step, in units of the population's spread per gene [-]
    feasible_fit : int — under constraints, once this many evaluated points are feasible the
        surrogate is fitted on the feasible points alone; 0: always on Deb's merit of all [-]

    The defaults are the best of the variants measured on the thesis AFSMC fitness at 900
    evaluations; the genes of lower bound 0 are searched on a log-like scale of 1.5 decades,
    the one change that beat the seed-to-seed noise. The measurements, and the variants that
    were not kept, are in docs/research/tuners.md. Deb's rules stay the default under
    constraints: on the real-robot AFSMC problem the epsilon schedule's gain was inside the
    seed-to-seed noise (docs/research/tuner-comparison.md, "Deb or ε"). ``popsize_end``,
    ``local_evals`` and ``feasible_fit`` are off by default; on that problem
    ``feasible_fit = 20`` with ``zero_decades = 0`` was the variant kept (same page, "Why JADE's
    real-robot runs end at about 3.39").
    """

    popsize: int = _at_least(4, 30)
    p_best: float = _at_least(0.0, 0.2, lo_open=True, hi=1.0)
    c: float = _at_least(0.0, 0.2, hi=1.0)
    mu_f0: float = _at_least(0.0, 0.5, lo_open=True, hi=1.0)
    mu_cr0: float = _at_least(0.0, 0.9, hi=1.0)
    stall: int = _at_least(1, 12)
    restart_spread: float = _at_least(0.0, 1e-3)
    screen: int = _at_least(1, 20)
    screen_start: int = _at_least(0, 90)
    fit_points: int = _at_least(1, 100)
    zero_decades: float = _at_least(0.0, 1.5)
    constraint_rule: str = field(default="deb", metadata={"choices": ("deb", "epsilon")})
    eps_theta: float = _at_least(0.0, 0.2, hi=1.0)
    eps_generations: int = _at_least(1, 15)
    eps_cp: float = _at_least(0.0, 5.0, lo_open=True)
    popsize_end: int = _at_least(0, 0)
    local_evals: int = _at_least(0, 0)
    local_step: float = _at_least(0.0, 1.0, lo_open=True)
    feasible_fit: int = _at_least(0, 0)

    def check(self) -> str | None:
        if self.popsize_end and not 4 <= self.popsize_end <= self.popsize:
            return (f"popsize_end must be 0 (off) or in [4, popsize = {self.popsize}], got "
                    f"{self.popsize_end}")
        return None

    def as_dict(self) -> dict:
        """The fields; the constraint-handling and end-of-budget ones only when they differ
        from their defaults, so that a table that does not use them hashes as its search
        settings alone."""
        d = asdict(self)
        for name in _OPTIONAL_FIELDS:
            if d[name] == _JADE_DEFAULTS[name]:
                del d[name]
        return d


_OPTIONAL_FIELDS = ("constraint_rule", "eps_theta", "eps_generations", "eps_cp", "popsize_end",
                   "local_evals", "local_step", "feasible_fit")
_JADE_DEFAULTS = {f.name: f.default for f in fields(JADESettings)}
