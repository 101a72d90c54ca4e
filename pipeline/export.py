"""A tune's chosen gains, with everything they need to run, as one document: JSON, YAML or a
ROS 2 parameter file (the library behind ``twmr export``; ``twmr simulate --gains-from`` reads
them back).

:func:`export_document` reads an experiment folder of ``twmr tune`` and gives, for each
controller asked for, the gains of its chosen run (the runs table's ``chosen`` column, the one
rule of :mod:`pipeline.study.selection`) with what a controller on a robot needs beside them:

- ``controllers.<name>``: ``run_id``, ``seed``, ``fitness`` (its tuning fitness) and ``gains``
  (``lambda1`` ... ``kd2``, or ``kx`` ... ``kd2`` for Kanayama), at full precision;
- ``controller_options``: every option of :class:`twmr_core.params.ControllerOptions` the
  experiment ran with (``den_eps`` [m], the derivative filter ``n_filter`` [1/s], the reaching
  law's ``alpha``, the adaptation rates, ``anti_windup`` and ``aw_tt`` [s], the command limits
  and the actuator-aware adaptation when on); ``membership.sigma1.a`` ... (the 7 triangles
  NB .. PB of Table 4.1 for sigma*_1 and sigma*_2, each a list of 7) and ``beta0.sigma1``,
  ``beta0.sigma2`` (beta-hat(0) of the 7 rules);
- ``nominal``: the controller's model (m [kg], I [kg m^2], d [m], r [m], L [m], L half the
  wheel distance); ``plant``: the robot simulated, its actuator limits included
  (``saturation``, ``tau_max`` [N m], the motor model);
- ``dt`` [s]: the control period (a list, one per scenario, if the scenarios differ);
- provenance: ``experiment``, ``config_hash``, ``git_commit`` and ``twmr_version`` of the tune,
  and ``fitness_metric``.

Floats are written as Python's ``repr`` (the shortest text that reads back as the same double:
at most 17 significant digits), so the gains read back bit for bit. JSON has no infinity: the
two shoulders of the membership functions (and an open side of the beta-hat box) are written as
the strings ``"-inf"`` and ``"inf"`` there; YAML writes ``-.inf`` and ``.inf``, which the ROS 2
parameter parser reads as doubles. A ROS 2 file is ``<node>: ros__parameters: <the document>``:
nested tables become dotted parameter names (``controllers.afsmc.gains.lambda1``), every list
is flat and of one type, and nothing is null.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from twmr_core.params import GENE_NAMES

from .errors import UserError
from .lock import HOLDER_FILE, LOCK_FILE, holder
from .storage import atomic_path
from .study import selection
from .tables import run_id
from .tableset import has_tables, table_meta
from .writer import experiment_folder, refuse_snapshot

__all__ = ["DEFAULT_NODE", "FORMATS", "FORMAT_VERSION", "GainSet", "check_out",
           "export_document", "gain_set", "gains_from", "option_differences",
           "options_document", "read_document", "render", "write_export"]

FORMATS = ("json", "yaml", "ros2")
SUFFIXES = {"json": (".json",), "yaml": (".yaml", ".yml"), "ros2": (".yaml", ".yml")}
DEFAULT_NODE = "twmr_controller"
FORMAT_VERSION = 1  # the document's layout; a reader refuses another
_NODE_RE = re.compile(r"^(/\*\*|/?([A-Za-z_][A-Za-z0-9_]*/)*[A-Za-z_][A-Za-z0-9_]*)$")
_SIGMAS = ("sigma1", "sigma2")
_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


# --------------------------------------------------------------------------------------------
# Reading the results
# --------------------------------------------------------------------------------------------


def _writer(folder: Path) -> str | None:
    """The command holding ``folder``'s lock, as its holder record names it ('tune',
    'robustness'; None when the record cannot be read)."""
    try:
        return json.loads((folder / HOLDER_FILE).read_text(encoding="utf-8"))["command"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _check_not_writing(folder: Path) -> None:
    """Refuse a folder that a ``twmr tune`` holds (or a writer that does not say what it is):
    its chosen runs may still change. A shared ``flock`` on the folder's lock file is refused
    while a writer holds its exclusive one; no lock file, no writer. A robustness study only
    adds its own table, and does not stop an export."""
    import fcntl

    try:
        fd = os.open(folder / LOCK_FILE, os.O_RDONLY)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
    except BlockingIOError:
        if _writer(folder) in (None, "tune"):
            raise UserError(f"{folder} is being written by {holder(folder)}: export its gains "
                            "when it ends (until then the chosen runs can change)") from None
    finally:
        os.close(fd)


def _complete(folder: Path, exp, runs, controller: str) -> None:
    """Refuse a controller whose runs are not all there and finished: its chosen run is
    decided over every seed of the experiment."""
    mine = runs[runs.controller == controller]
    have = set(mine.run_id)
    missing = [run_id(controller, s) for s in exp.seeds if run_id(controller, s) not in have]
    unfinished = ([] if "finished" not in mine.columns
                  else list(mine.run_id[~mine.finished.astype(bool)]))
    if missing or unfinished:
        what = (f"lacks the run{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
                if missing else
                f"holds the unfinished run{'s' if len(unfinished) > 1 else ''} "
                f"{', '.join(unfinished)}")
        raise UserError(f"{folder}: {controller} {what} (a tune stopped or still running): "
                        f"twmr tune --resume completes it; the chosen run is decided over "
                        f"every seed")


def _chosen_rows(folder: Path, exp, runs, controllers) -> dict:
    """{controller: its chosen run's row of the runs table}."""
    from .robustness import load_picks

    held = list(dict.fromkeys(runs.controller))
    if not controllers:
        controllers = held
    for c in controllers:
        if c not in held:
            raise UserError(f"--controller {c}: {folder} holds no run of {c!r} (it holds "
                            f"{', '.join(held)})")
    out = {}
    for c in dict.fromkeys(controllers):
        _complete(folder, exp, runs, c)
        if "chosen" in runs.columns:
            rows = runs[(runs.controller == c) & runs.chosen.astype(bool)]
            if len(rows) != 1:
                raise UserError(f"{folder / 'runs.parquet'}: {len(rows)} runs of {c} are "
                                "marked chosen, not one (a damaged table: twmr tune --resume "
                                "rebuilds it)")
            out[c] = rows.iloc[0]
        else:  # a folder written before the column: the same rule, applied here
            out[c] = selection.chosen_run(exp, selection.with_run_scores(runs), c,
                                          load_picks(folder))
    return out


def _plain(x):
    """``x`` with every number a Python float (bools kept), arrays as lists."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_plain(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, float, np.integer, np.floating)):
        return float(x)
    return x


def options_document(options) -> dict:
    """The ``controller_options`` table of :class:`twmr_core.params.ControllerOptions`: its
    ``as_dict`` (the command limits and the adaptation box only when on), every number a
    float, the membership triangles and beta-hat(0) as flat lists per sigma*."""
    d = _plain(options.as_dict())
    mf = np.asarray(options.membership, dtype=float)
    d["membership"] = {s: {abc: [float(v) for v in mf[i, :, k]] for k, abc in enumerate("abc")}
                       for i, s in enumerate(_SIGMAS)}
    b0 = np.asarray(options.beta0, dtype=float)
    d["beta0"] = {s: [float(v) for v in b0[i]] for i, s in enumerate(_SIGMAS)}
    return d


def _tuned(results: str | os.PathLike, flag: str) -> tuple:
    """(the experiment folder, its Experiment, its runs table) of ``results``, refused when a
    writer holds it (see :func:`_check_not_writing`) or its table set is damaged."""
    from .robustness import load_runs

    folder = experiment_folder(results, flag)
    if not folder.is_dir():
        raise UserError(f"{flag} {results}: no such results folder")
    _check_not_writing(folder)
    try:
        exp, runs = load_runs(folder)
    except UserError as exc:  # its hint names --results
        raise UserError(str(exc).replace("to --results", f"to {flag}")) from None
    return folder, exp, runs


def _document(folder: Path, exp, runs, controllers) -> dict:
    chosen = _chosen_rows(folder, exp, runs, controllers)
    meta = table_meta(folder)
    dts = [float(s.dt) for s in exp.scenarios]
    doc = {"twmr_export": FORMAT_VERSION, "experiment": exp.name,
           "config_hash": str(meta.get("config_hash") or exp.config_hash())}
    if meta.get("git_commit"):
        doc["git_commit"] = str(meta["git_commit"])
    version = (meta.get("versions") or {}).get("twmr")
    if version:
        doc["twmr_version"] = str(version)
    doc["fitness_metric"] = exp.fitness.metric
    doc["controllers"] = {
        c: {"run_id": str(row.run_id), "seed": int(row.seed),
            "fitness": float(row.best_fitness),
            "gains": {g: float(row[g]) for g in GENE_NAMES[c]}}
        for c, row in chosen.items()}
    doc["dt"] = dts[0] if len(set(dts)) == 1 else dts
    doc["controller_options"] = options_document(exp.options)
    nominal = exp.nominal.as_dict()
    doc["nominal"] = _plain({k: nominal[k] for k in ("m", "I", "d", "r", "L")})
    doc["plant"] = _plain(exp.plant.as_dict())
    return doc


def export_document(results: str | os.PathLike, controllers=None) -> dict:
    """The export of the chosen gains of ``controllers`` (default: every controller the
    results hold) of the experiment folder ``results`` (see the module's docstring).

    Raises
    ------
    UserError — no such folder, no runs, a controller it does not hold, a folder that a tune
        is writing, runs missing or unfinished, a damaged table set
    """
    return _document(*_tuned(results, "--results"), controllers)


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


class _Quoted(str):
    """A string value written in double quotes, so that no YAML reader (the ROS 2 parser
    included) takes a hash such as '1234e5678901' for a number."""


def _quoted(x):
    if isinstance(x, dict):
        return {k: _quoted(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_quoted(v) for v in x]
    return _Quoted(x) if isinstance(x, str) else x


def _header(doc: dict) -> str:
    runs = ", ".join(f"{c} {d['run_id']}" for c, d in doc["controllers"].items())
    names = list(doc["controllers"])
    # simulate refuses a file of several controllers without --controller: the hint says so
    pick = (f" --controller {names[0]}" if len(names) == 1
            else f"\n#   --controller {{{','.join(names)}}}")
    return (f"# twmr export (format {doc['twmr_export']}): the chosen gains of experiment "
            f"{doc['experiment']}\n# (config {doc['config_hash']}): {runs}. SI units (m, kg, s, "
            "rad, N m).\n# membership.sigmaN.{a,b,c}: the triangles of the rules NB..PB of "
            "sigma*_N; beta0.sigmaN: beta-hat(0)\n# of those rules. Replay: twmr simulate "
            f"--config EXPERIMENT.toml --gains-from THIS_FILE{pick}\n")


def render(doc: dict, fmt: str, node: str | None = None) -> str:
    """The text of ``doc`` in ``fmt`` ('json', 'yaml' or 'ros2'; ``node``: the ROS 2 node's
    name, default :data:`DEFAULT_NODE`, possibly with its namespace: '/robot/tracker').

    Raises
    ------
    UserError — an unknown format, a node name ROS 2 would refuse, or a node without ros2
    """
    import yaml

    if fmt not in FORMATS:
        raise UserError(f"--format {fmt}: choose one of {', '.join(FORMATS)}")
    if node is not None and fmt != "ros2":
        raise UserError(f"--node {node}: a node name is for --format ros2, not {fmt}")
    if fmt == "json":
        return json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n"
    if fmt == "ros2":
        node = DEFAULT_NODE if node is None else node
        if not _NODE_RE.match(node):
            raise UserError(f"--node {node!r}: a ROS 2 node name is letters, digits and '_' "
                            "(not starting with a digit), optionally after a namespace such "
                            "as /robot/")
        doc = {node: {"ros__parameters": doc}}

    class Dumper(yaml.SafeDumper):
        pass

    # tables one key a line, lists on one line, strings quoted
    Dumper.add_representer(_Quoted, lambda d, s: d.represent_scalar(
        "tag:yaml.org,2002:str", str(s), style='"'))
    Dumper.add_representer(dict, lambda d, m: d.represent_mapping(
        "tag:yaml.org,2002:map", m.items(), flow_style=False))
    Dumper.add_representer(list, lambda d, x: d.represent_sequence(
        "tag:yaml.org,2002:seq", x, flow_style=True))
    body = yaml.dump(_quoted(doc), Dumper=Dumper, sort_keys=False, width=100,
                     allow_unicode=True)
    return _header(doc if fmt == "yaml" else doc[node]["ros__parameters"]) + body


def check_out(out: str | os.PathLike, fmt: str) -> Path:
    """The path ``--out`` names for a file in ``fmt``, refused before anything is computed when
    it is a folder, lies in a table set, or ends in another format's suffix.

    Raises
    ------
    UserError — one line naming --out
    """
    path = refuse_snapshot(out, "--out")
    if has_tables(path.parent):  # manifest.json and the tables are the tune's to write
        raise UserError(f"--out {out}: inside the results folder {path.parent}, whose files "
                        "the tune writes: give a path outside it")
    if path.is_dir():
        raise UserError(f"--out {out}: a folder; give a file name such as "
                        f"{Path(out) / ('gains' + SUFFIXES[fmt][0])}")
    if path.suffix.lower() not in SUFFIXES[fmt]:
        raise UserError(f"--out {out}: --format {fmt} writes {' or '.join(SUFFIXES[fmt])}, "
                        f"not {path.suffix or 'a name without a suffix'}")
    return path


def write_export(text: str, out: str | os.PathLike) -> Path:
    """Write ``text`` to ``out`` atomically (a reader sees the old file or the new one)."""
    with atomic_path(out) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return Path(out)


# --------------------------------------------------------------------------------------------
# Reading an export back
# --------------------------------------------------------------------------------------------


def _decoded(x):
    """JSON's "inf", "-inf", "nan" strings as floats again."""
    if isinstance(x, dict):
        return {k: _decoded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_decoded(v) for v in x]
    return _NONFINITE.get(x, x) if isinstance(x, str) else x


def _find_documents(tree, found: list) -> None:
    """Every ``ros__parameters`` table of a ROS 2 parameter file that holds a twmr export."""
    if not isinstance(tree, dict):
        return
    params = tree.get("ros__parameters")
    if isinstance(params, dict) and "twmr_export" in params:
        found.append(params)
    for k, v in tree.items():
        if k != "ros__parameters":
            _find_documents(v, found)


def read_document(path: str | os.PathLike) -> dict:
    """The document of an export file (any of the three formats), as :func:`export_document`
    gave it.

    Raises
    ------
    UserError — no such file, not JSON or YAML, not a twmr export, or another layout version
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"--gains-from {path}: no such file or results folder") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"--gains-from {path}: cannot read: {exc}") from None
    try:
        # JSON first: YAML 1.1 (PyYAML) reads JSON's 1e-06 as a string
        tree = json.loads(text) if text.lstrip().startswith("{") else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as exc:
        raise UserError(f"--gains-from {path}: neither JSON nor YAML "
                        f"({' '.join(str(exc).split())})") from None
    if isinstance(tree, dict) and "twmr_export" in tree:
        doc = tree
    else:
        found: list = []
        _find_documents(tree, found)
        if len(found) != 1:
            raise UserError(f"--gains-from {path}: " + (
                "not a twmr export (no twmr_export key, nor a ROS 2 node whose "
                "ros__parameters hold one): write one with twmr export" if not found else
                f"{len(found)} ROS 2 nodes hold a twmr export; keep one"))
        doc = found[0]
    if doc.get("twmr_export") != FORMAT_VERSION:
        raise UserError(f"--gains-from {path}: twmr_export = {doc.get('twmr_export')!r}; this "
                        f"twmr reads format {FORMAT_VERSION}")
    if isinstance(doc.get("controller_options"), dict):  # the only place infinities go
        doc = {**doc, "controller_options": _decoded(doc["controller_options"])}
    return doc


class GainSet(NamedTuple):
    """Gains to replay: the controller, its genes in :data:`twmr_core.GENE_NAMES` order, the run
    they come from, and the controller options they were tuned with (the export's
    ``controller_options``)."""

    controller: str
    genes: tuple
    run_id: str
    options: dict


def _number(x, where: str) -> float:
    try:
        v = float(x)  # a hand-edited YAML's 1e-06 is a string to PyYAML
    except (TypeError, ValueError):
        raise UserError(f"{where} = {x!r} is not a number") from None
    if isinstance(x, bool) or not math.isfinite(v):
        raise UserError(f"{where} = {x!r} is not a finite number")
    return v


def gain_set(doc: dict, controller: str | None, source: str) -> GainSet:
    """The :class:`GainSet` of ``controller`` in an export document (the only one it holds
    when None).

    Raises
    ------
    UserError — no such controller, a gain missing or not a finite number
    """
    ctrls = doc.get("controllers")
    if not isinstance(ctrls, dict) or not ctrls:
        raise UserError(f"--gains-from {source}: no controllers in the export")
    if controller is None:
        if len(ctrls) > 1:
            raise UserError(f"--gains-from {source} holds the gains of {', '.join(ctrls)}: "
                            "give --controller")
        controller = next(iter(ctrls))
    if controller not in ctrls:
        raise UserError(f"--controller {controller}: {source} holds the gains of "
                        f"{', '.join(ctrls)} only")
    if controller not in GENE_NAMES:
        raise UserError(f"--gains-from {source}: unknown controller {controller!r}")
    entry = ctrls[controller]
    gains = entry.get("gains") if isinstance(entry, dict) else None
    if not isinstance(gains, dict):
        raise UserError(f"--gains-from {source}: controllers.{controller} has no gains table")
    missing = [g for g in GENE_NAMES[controller] if g not in gains]
    if missing:
        raise UserError(f"--gains-from {source}: controllers.{controller}.gains lacks "
                        f"{', '.join(missing)}")
    genes = tuple(_number(gains[g], f"{source}: controllers.{controller}.gains.{g}")
                  for g in GENE_NAMES[controller])
    return GainSet(controller, genes, str(entry.get("run_id", controller)),
                   doc.get("controller_options") or {})


def gains_from(source: str | os.PathLike, controller: str | None = None) -> tuple:
    """The gains ``--gains-from`` names: an export file, or an experiment folder of ``twmr
    tune`` (its chosen run's gains, exactly as :func:`export_document` exports them).

    Returns
    -------
    (GainSet, Experiment or None) — the folder's experiment; None for a file
    """
    path = Path(source)
    if path.is_dir():
        folder, exp, runs = _tuned(path, "--gains-from")
        doc = _document(folder, exp, runs, None if controller is None else [controller])
        return gain_set(doc, controller, str(source)), exp
    return gain_set(read_document(path), controller, str(source)), None


def option_differences(tuned: dict, options) -> list:
    """The controller options in which ``options`` (a ControllerOptions) differ from those an
    export's gains were tuned with (``tuned``, its ``controller_options``), as 'key = value
    (tuned with value)' phrases."""
    now = options_document(options)

    def shown(d, k):
        v = d.get(k, "off")
        return "(other values)" if isinstance(v, (dict, list)) else repr(v)

    return [f"{k} = {shown(now, k)} (tuned with {shown(tuned, k)})"
            for k in sorted(set(now) | set(tuned)) if now.get(k) != tuned.get(k)]
