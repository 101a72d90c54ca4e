"""The experiment: one frozen, fully validated :class:`Experiment`, built from a config mapping
(a parsed TOML file) by :func:`experiment_from_dict`, with its canonical form
(:meth:`Experiment.to_dict`) and hash (:meth:`Experiment.config_hash`)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from twmr_core.disturbances import DisturbanceSpec
from twmr_core.params import CONTROLLERS, ControllerOptions, RobotParams

from ..study.algorithms import ALGORITHMS, SETTINGS_SECTIONS, capability_error
from .sections import (
    _NAME_RE,
    DeploySettings,
    FinalPickSettings,
    FitnessSettings,
    GASettings,
    NoiseSpec,
    NSGA2Settings,
    UncertaintySpec,
)
from .source import MAX_SEED, MAX_SEEDS
from .validate import (
    _TOP,
    _V,
    ConfigError,
    _algorithm_settings,
    _bounds,
    _deploy,
    _disturbance,
    _final_pick,
    _fitness,
    _ga,
    _nsga2,
    _options,
    _robot,
    _scenarios,
    _uncertainty,
    _unique,
)


@dataclass(frozen=True)
class Experiment:
    """A validated experiment (build it with :func:`load_experiment` or
    :func:`experiment_from_dict`, not directly).

    Attributes
    ----------
    name, description : str
    controllers : tuple of str — each of 'afsmc', 'smc', 'kanayama'
    seeds : tuple of int — one GA run per controller and seed
    scenarios : tuple of ScenarioSpec — the base scenario set
    nominal : RobotParams — the controller's model
    plant : RobotParams — the simulated robot (keys not given inherit the nominal's)
    options : ControllerOptions
    bounds : tuple of (controller, ((gene, lo, hi), ...)) — for all three controllers
    ga, fitness, disturbance, noise, uncertainty : the sections
    validation : tuple of ScenarioSpec — held-out scenarios (``[[validation]]``), never in the
        fitness; each run's chosen gains are evaluated on them after tuning
    nsga2 : NSGA2Settings
    final_pick : FinalPickSettings — the final pick on fresh plants (off by default)
    deploy : DeploySettings or None — what makes a chosen run deployable (``[deploy]``,
        :mod:`pipeline.deploy`); None: the experiment is not judged
    algorithm_settings : tuple of (section, settings) — the algorithms' own sections
        (``[cmaes]``, ``[jade]``: :data:`pipeline.study.algorithms.SETTINGS_SECTIONS`) that
        differ from their defaults, sorted by section; read them with :meth:`settings_of`
    source : str — where it came from (for messages; not part of the config)
    """

    name: str
    description: str
    controllers: tuple
    seeds: tuple
    scenarios: tuple
    nominal: RobotParams
    plant: RobotParams
    options: ControllerOptions
    bounds: tuple
    ga: GASettings
    fitness: FitnessSettings
    disturbance: DisturbanceSpec
    noise: NoiseSpec
    uncertainty: UncertaintySpec
    validation: tuple = ()
    nsga2: NSGA2Settings = NSGA2Settings()
    final_pick: FinalPickSettings = FinalPickSettings()
    algorithm_settings: tuple = ()
    deploy: DeploySettings | None = None
    source: str = field(default="<dict>", compare=False)

    # -- canonical form -------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The canonical, fully defaulted config (plain JSON types; TOML-shaped); the
        ``validation``, ``nsga2``, ``final_pick``, ``deploy`` and algorithm-settings tables
        only when given (``nsga2``, ``final_pick`` and the algorithms' only when they differ
        from their defaults), so that a config without them hashes as it always has."""
        d = {
            "name": self.name,
            "description": self.description,
            "controllers": list(self.controllers),
            "seeds": list(self.seeds),
            "scenarios": [s.as_dict() for s in self.scenarios],
            "robot": {"nominal": self.nominal.as_dict(), "plant": self.plant.as_dict()},
            "controller": self.options.as_dict(),
            "bounds": {c: {g: [lo, hi] for g, lo, hi in b} for c, b in self.bounds},
            "ga": self.ga.as_dict(),
            "fitness": self.fitness.as_dict(),
            "disturbance": self.disturbance.as_dict(),
            "noise": self.noise.as_dict(),
            "uncertainty": self.uncertainty.as_dict(),
        }
        if self.validation:
            d["validation"] = [s.as_dict() for s in self.validation]
        if self.nsga2 != NSGA2Settings():
            d["nsga2"] = self.nsga2.as_dict()
        if self.final_pick.active:
            d["final_pick"] = self.final_pick.as_dict()
        for section, settings in self.algorithm_settings:
            d[section] = settings.as_dict()
        if self.deploy is not None:
            d["deploy"] = self.deploy.as_dict()
        return d

    def settings_of(self, algorithm: str):
        """The settings of ``algorithm`` (a name of the registry) this experiment configures:
        its section's, or the class's defaults when the file has none; None for an algorithm
        without a settings section."""
        spec = ALGORITHMS[algorithm]
        for section, settings in self.algorithm_settings:
            if section == spec.section:
                return settings
        cls = spec.settings_class()
        return None if cls is None else cls()

    def unused_settings(self) -> tuple:
        """The algorithm-settings sections given for an algorithm other than ``ga.algorithm``
        (``twmr tune`` warns of them: they change the config hash, not the run)."""
        return tuple(s for s, _ in self.algorithm_settings
                     if SETTINGS_SECTIONS[s] != self.ga.algorithm)

    def config_hash(self, exclude: tuple = ()) -> str:
        """12 hex digits of the sha256 of the canonical JSON (top-level keys in ``exclude``
        left out)."""
        d = {k: v for k, v in self.to_dict().items() if k not in exclude}
        text = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def with_overrides(self, **changes) -> Experiment:
        """A re-validated copy with top-level keys replaced (e.g. ``seeds=[1, 2]``)."""
        d = self.to_dict()
        for k, v in changes.items():
            if k not in d:
                raise ConfigError(f"{self.source}: unknown key {k}")
            d[k] = list(v) if isinstance(v, tuple) else v
        return experiment_from_dict(d, self.source)

    # -- genes ----------------------------------------------------------------------------

    def bounds_array(self, controller: str) -> np.ndarray:
        """Gene bounds, shape (n_genes, 2): column 0 lo, column 1 hi, in GENE_NAMES order."""
        for c, b in self.bounds:
            if c == controller:
                return np.array([[lo, hi] for _, lo, hi in b], dtype=float)
        raise KeyError(controller)


def experiment_from_dict(d: dict, source: str = "<dict>") -> Experiment:
    """Validate a config mapping (a parsed TOML file) and build the :class:`Experiment`.

    Parameters
    ----------
    d : dict — the config; missing keys take their defaults (experiments/README.md)
    source : str — the file name used in error messages

    Raises
    ------
    ConfigError — on the first unknown key, wrong type or out-of-range value, naming it
    """
    v = _V(source)
    d = v.table(d, "", _TOP)

    stem = Path(source).stem if source not in ("<dict>", "") else "experiment"
    name = v.string(d.get("name", stem), "name")
    if not _NAME_RE.match(name):
        v.fail(f"name must be letters, digits, '.', '_' or '-' (it names the results folder), "
               f"got {name!r}")
    description = v.string(d.get("description", ""), "description")

    ctrl = d.get("controllers", ["afsmc", "smc"])
    if not isinstance(ctrl, list) or not ctrl:
        v.fail(f"controllers must be a non-empty list such as [\"afsmc\", \"smc\"], got {ctrl!r}")
    controllers = tuple(v.string(c, f"controllers[{i}]", tuple(CONTROLLERS))
                        for i, c in enumerate(ctrl))
    _unique(v, list(controllers), "controllers")

    seeds_raw = d.get("seeds", [0])
    if not isinstance(seeds_raw, list) or not seeds_raw:
        v.fail(f"seeds must be a non-empty list of integers >= 0, got {seeds_raw!r}")
    if len(seeds_raw) > MAX_SEEDS:
        v.fail(f"seeds: {len(seeds_raw):,} seeds, more than the {MAX_SEEDS:,} one command runs")
    seeds = tuple(v.integer(s, f"seeds[{i}]", lo=0, hi=MAX_SEED)  # the tables' int64
                  for i, s in enumerate(seeds_raw))
    _unique(v, list(seeds), "seeds")

    robot = v.table(d.get("robot"), "robot", ("nominal", "plant"))
    nominal = _robot(v, robot.get("nominal"), "robot.nominal", RobotParams())
    plant = _robot(v, robot.get("plant"), "robot.plant", nominal)
    options = _options(v, d.get("controller"))
    # a path's derived limits need the robot and the command limits
    scenarios = _scenarios(v, d.get("scenarios"), "scenarios", plant, options)

    fitness = _fitness(v, d.get("fitness"), len(scenarios))
    validation = () if "validation" not in d else _scenarios(v, d["validation"], "validation",
                                                                  plant, options)
    ga = _ga(v, d.get("ga"))
    if fitness.resample != "never" and fitness.robust == "none":
        v.fail(f"fitness.resample = {fitness.resample!r} needs a robust fitness (fitness.robust "
               f"!= \"none\")")
    why = capability_error(ga.algorithm, constraints=bool(fitness.constraints),
                           n_objectives=len(fitness.objective_names),
                           resampling=fitness.resample != "never")
    if why:
        v.fail(why)
    algorithm_settings = _settings_sections(v, d)
    _check_local_phase(v, dict(algorithm_settings).get("jade"), ga)
    return Experiment(
        name=name, description=description, controllers=controllers, seeds=seeds,
        scenarios=scenarios, nominal=nominal, plant=plant, options=options,
        bounds=_bounds(v, d.get("bounds")), ga=ga,
        fitness=fitness,
        disturbance=_disturbance(v, d.get("disturbance")),
        noise=NoiseSpec(v.vector(v.table(d.get("noise"), "noise", ("std",)).get(
            "std", [0.0] * 5), "noise.std", 5, lo=0.0)),
        uncertainty=_uncertainty(v, d.get("uncertainty")),
        validation=validation,
        nsga2=_nsga2(v, d.get("nsga2"), len(fitness.objective_names)),
        final_pick=_final_pick(v, d.get("final_pick"), fitness),
        algorithm_settings=algorithm_settings,
        deploy=_deploy(v, d.get("deploy")),
        source=source,
    )


def _check_local_phase(v: _V, jade, ga) -> None:
    """JADE's local end phase must leave it a generation of its own after the initial
    population: a larger ``local_evals`` would turn the whole run into the local search."""
    if jade is None or not jade.local_evals:
        return
    total = ga.population * ga.generations
    room = total - 2 * jade.popsize
    if jade.local_evals > room:
        v.fail(f"jade.local_evals = {jade.local_evals} leaves JADE less than one generation of "
               f"the budget ga.population x ga.generations = {total} evaluations (at most "
               f"{max(room, 0)} with jade.popsize = {jade.popsize})")


def _settings_sections(v: _V, d: dict) -> tuple:
    """The algorithm-settings sections of ``d`` that differ from their class's defaults (a
    section that spells out the defaults is one not given: the same run, the same hash)."""
    out = []
    for section, algorithm in sorted(SETTINGS_SECTIONS.items()):
        if section not in d:
            continue
        cls = ALGORITHMS[algorithm].settings_class()
        settings = _algorithm_settings(v, d[section], section, cls)
        if settings != cls():
            out.append((section, settings))
    return tuple(out)
