"""The layout's promises: no import cycles in pipeline/ (function-level imports included), no
module over 600 lines, no issue numbers in code or tests, a library that does not import its
command line, and a command line that starts without the numerical libraries."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PIPELINE = ROOT / "pipeline"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict:
    return {_module_name(p): p for p in sorted(PIPELINE.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(name: str, path: Path, top_level_only: bool) -> set:
    """The pipeline modules ``name`` imports: at import time only (module body), or anywhere
    in the file (function bodies included); never under ``if TYPE_CHECKING``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    nodes, stack = [], list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            nodes.append(node)
        elif isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
        elif isinstance(node, ast.If):
            stack.extend(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            stack.extend(node.body + node.orelse + node.finalbody
                         + [n for h in node.handlers for n in h.body])
        elif not top_level_only:
            stack.extend(ast.iter_child_nodes(node))
    out = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
            continue
        base = node.module or ""
        if node.level:
            anchor = package.split(".")
            anchor = anchor[: len(anchor) - node.level + 1]
            base = ".".join(anchor + ([base] if base else []))
        out.add(base)
        out.update(f"{base}.{a.name}" for a in node.names)  # `from . import x` names a module
    known = _modules()
    found = set()
    for mod in out:
        # importing a.b.c runs a, a.b and a.b.c
        parts = mod.split(".")
        found.update(".".join(parts[:i]) for i in range(1, len(parts) + 1)
                     if ".".join(parts[:i]) in known)
    found.discard(name)
    return found


def _cycle(graph: dict) -> list | None:
    """One cycle of ``graph`` (a list of nodes, first == last), or None."""
    colour, stack = {}, []

    def visit(n):
        colour[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if colour.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in colour and (c := visit(m)):
                return c
        stack.pop()
        colour[n] = 2
        return None

    for n in sorted(graph):
        if n not in colour and (c := visit(n)):
            return c
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def _import_graph(top_level_only: bool) -> dict:
    graph = {}
    for name, path in _modules().items():
        # a package's __init__ runs before its submodules, so a submodule importing its own
        # package is not a cycle; only the package importing the submodule back would be
        graph[name] = {m for m in _imports(name, path, top_level_only=top_level_only)
                       if not name.startswith(m + ".")}
    return graph


def test_no_import_cycles_in_pipeline():
    graph = _import_graph(top_level_only=True)
    assert "pipeline.study.objective" in graph["pipeline.tune"]  # the walk sees relative imports
    assert _cycle(graph) is None


def test_no_import_cycles_through_function_level_imports():
    """An import inside a function hides a cycle from the import-time walk, not from the
    design: two modules that need each other are one concept split in two."""
    graph = _import_graph(top_level_only=False)
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_import_walk_sees_function_level_imports(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                    "    from .tune import TuneResult\n\n\nclass C:\n    def f(self):\n"
                    "        from .storage import write_table\n", encoding="utf-8")
    assert _imports("pipeline.m", path, top_level_only=False) == {"pipeline", "pipeline.storage"}
    assert _imports("pipeline.m", path, top_level_only=True) == set()


MAX_LINES = 600
# Python code of the project: the library, the kernels, the tools and the research scripts
CODE_DIRS = ("pipeline", "twmr_core", "tools", "docs/research")


def _code_files(dirs=CODE_DIRS) -> list:
    return sorted(p for d in dirs for p in (ROOT / d).rglob("*.py"))


def test_no_module_over_600_lines():
    long = {str(p.relative_to(ROOT)): n for p in _code_files(CODE_DIRS + ("tests",))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert long == {}, f"split these modules (at most {MAX_LINES} lines each): {long}"


# "issue N", "issue #N", "(issue N)", "issues N and M", "issue-N", "issueN_pareto", and "#N"
# after a space or an opening bracket (N a number); a markdown anchor such as
# "(#7-robustness)" is not one
ISSUE_NUMBER = re.compile(r"\bissues?[\s_-]*#?\d+|(?:^|[\s(\[])#\d+\b(?!-)", re.IGNORECASE)


# The examples hold "{n}" where the number goes, so that this file names no issue itself and
# is checked like every other one.
@pytest.mark.parametrize("text, found", [
    ("the keys of issue {n}", True), ("see issue #{n}.", True), ("(issue {n})", True),
    ("Issue {n}'s cases", True), ("issue{n}_pareto.py", True), ("fixed in #{n}", True),
    ("issues {n} and {m}", True), ("the issue-{n} keys", True),
    ("an issue with the bounds", False), ("issues of the fit", False),
    ("[7 robustness](#7-robustness)", False), ("color = '#1f77b4'", False),
    ("# {n} scenarios", False),
])
def test_the_issue_number_pattern(text, found):
    assert bool(ISSUE_NUMBER.search(text.format(n=13, m=9))) is found


def test_no_issue_numbers_in_code_or_tests():
    """Comments say why the code is as it is, not which issue brought it."""
    files = _code_files(CODE_DIRS + ("tests",)) + sorted((ROOT / "experiments").glob("*.toml"))
    files += [ROOT / "Makefile", ROOT / "pyproject.toml"]
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
            for p in files for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
            if ISSUE_NUMBER.search(line)]
    assert hits == []


def _config_modules() -> dict:
    return {n: p for n, p in _modules().items()
            if n == "pipeline.config" or n.startswith("pipeline.config.")}


def test_config_is_a_leaf_of_the_study():
    mods = _config_modules()
    assert "pipeline.config.schema" in mods  # config is a package of small modules
    deps = set().union(*(_imports(n, p, top_level_only=False) for n, p in mods.items()))
    assert deps - set(mods) <= {"pipeline", "pipeline.errors", "pipeline.study",
                                "pipeline.study.algorithms"}, deps


# what reads a file, parses TOML or touches the file system
_FILE_IO = {"open", "read_bytes", "read_text", "write_text", "write_bytes", "exists", "glob",
            "tomllib", "tomli", "os", "shutil"}


def _file_io_names(path: Path) -> set:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    names |= {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
              for a in n.names}
    return names & _FILE_IO


def test_the_config_schema_reads_no_file():
    """The schema (sections, validation, the Experiment) is pure: only pipeline.config.load
    and the NumPy-free first reading of pipeline.config.source read the experiment file."""
    io = {n: sorted(_file_io_names(p)) for n, p in _config_modules().items()
          if n not in ("pipeline.config", "pipeline.config.load", "pipeline.config.source")}
    assert "pipeline.config.schema" in io
    assert all(not v for v in io.values()), io
    assert _file_io_names(PIPELINE / "config" / "load.py")  # the check sees a reader


def test_no_library_module_imports_the_cli():
    offenders = [name for name, path in _modules().items()
                 if not (name == "pipeline.cli" or name.startswith("pipeline.cli."))
                 and any(m == "pipeline.cli" or m.startswith("pipeline.cli.")
                         for m in _imports(name, path, top_level_only=False))]
    assert offenders == []


def _loaded_after(code: str) -> set:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\n"
                          "print(' '.join(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True, cwd=ROOT).stdout
    return set(out.split())


def test_importing_the_cli_loads_no_numerical_library():
    loaded = _loaded_after("import pipeline.cli")
    assert "numba" not in loaded and "numpy" not in loaded


def _help_run(argv: list) -> tuple[set, str]:
    """The modules loaded by ``twmr <argv>`` in a fresh interpreter, and what it printed."""
    code = ("import contextlib, io, sys\nfrom pipeline.cli import main\nbuf = io.StringIO()\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(buf):\n"
            f"    main({argv!r})\n"
            "print(buf.getvalue(), file=sys.stderr)\nprint(' '.join(sorted(sys.modules)))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=ROOT)
    return set(done.stdout.split()), done.stderr


def test_help_lists_every_command_and_loads_none_of_them():
    from pipeline.cli import COMMANDS

    loaded, text = _help_run(["--help"])
    assert all(name in text for name in COMMANDS)
    assert not {modname for modname, _ in COMMANDS.values()} & loaded
    assert "numpy" not in loaded and "numba" not in loaded


def test_tune_help_loads_its_command_but_neither_numpy_nor_numba():
    loaded, text = _help_run(["tune", "--help"])
    assert "--config" in text and "--force" in text
    assert "pipeline.cli.tune" in loaded and "pipeline.cli.simulate" not in loaded
    assert "numpy" not in loaded and "numba" not in loaded


def _cli_run(argv: list, cwd: Path) -> tuple[set, int, str]:
    """The modules loaded by ``twmr <argv>`` in a fresh interpreter, its exit status and what
    it wrote to stderr."""
    code = ("import sys\nfrom pipeline.cli import main\ntry:\n"
            f"    code = main({argv!r})\nexcept SystemExit as exc:\n    code = exc.code\n"
            "print(' '.join(sorted(sys.modules)))\nprint(code)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=cwd)
    modules, code = done.stdout.rstrip("\n").split("\n")[-2:]
    return set(modules.split()), int(code), done.stderr


@pytest.mark.parametrize("argv", [["simulate", "--help"], ["report", "--help"],
                                  ["robustness", "--help"], ["compare-tuners", "--help"],
                                  ["path", "--help"]])
def test_every_help_loads_neither_numpy_nor_numba(argv, tmp_path):
    loaded, code, _ = _cli_run(argv, ROOT)
    assert code == 0
    assert "numpy" not in loaded and "numba" not in loaded, argv


@pytest.mark.parametrize("text, argv, message", [
    (None, [], "missing.toml: no such experiment file"),
    ('name = "x"\nseed = [1]\n', [], "unknown key seed (allowed: name, description"),
    ('name = "x"\n[ga\n', [], "invalid TOML"),
    ("", [], "the file sets nothing"),
    ('name = "x"\n', ["--n-jobs", "0"], "--n-jobs must be an integer >= 1"),
    ('name = "x"\n', ["--scheduler", "tcp://h:1"], "--scheduler is only used with"),
])
def test_tune_input_errors_come_back_before_numpy_and_numba(text, argv, message, tmp_path):
    cfg = tmp_path / ("missing.toml" if text is None else "x.toml")
    if text is not None:
        cfg.write_text(text)
    loaded, code, err = _cli_run(["tune", "--config", cfg.name, "--out", "r", *argv], tmp_path)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert "numpy" not in loaded and "numba" not in loaded
    assert not (tmp_path / "r").exists()


def test_simulate_argument_errors_come_back_before_numpy_and_numba(tmp_path):
    loaded, code, err = _cli_run(["simulate", "--T", "-1"], tmp_path)
    assert code == 2 and "--T must be > 0" in err
    assert "numpy" not in loaded and "numba" not in loaded


def test_the_precheck_says_what_the_full_validation_says(tmp_path):
    """The NumPy-free first reading of an experiment file and the full validation give one
    message for the errors they both find."""
    from pipeline.config import ConfigError, load_experiment
    from pipeline.config.source import precheck

    for i, text in enumerate(('name = "x"\nseedz = 1\n', "", "name = \n")):
        cfg = tmp_path / f"c{i}.toml"
        cfg.write_text(text)
        with pytest.raises(ConfigError) as early:
            precheck(cfg)
        with pytest.raises(ConfigError) as full:
            load_experiment(cfg)
        assert str(early.value) == str(full.value)


def test_the_cli_choice_names_are_the_simulators():
    from twmr_core.names import CONTROLLER_NAMES, TRAJECTORY_NAMES
    from twmr_core.params import CONTROLLERS
    from twmr_core.references import TRAJECTORIES

    assert CONTROLLER_NAMES == tuple(CONTROLLERS)
    assert TRAJECTORY_NAMES == tuple(TRAJECTORIES)


# what runs the simulator: its batch and kernel modules, and the names that call them
_KERNEL_MODULES = ("twmr_core.batch", "twmr_core.kernels")
_KERNEL_NAMES = {"simulate", "evaluate_batch", "run_fast", "pack_scenarios",
                 "split_over_threads"}


def _kernel_uses(path: Path) -> list:
    """The imports of ``path`` (anywhere in the file) that reach the simulator's kernels."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.startswith(_KERNEL_MODULES)]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            if node.module.startswith(_KERNEL_MODULES):
                out.append(node.module)
            elif node.module.startswith("twmr_core"):
                out += [f"{node.module}.{a.name}" for a in node.names if a.name in _KERNEL_NAMES]
    return out


def test_the_report_runs_no_kernel():
    mods = {n: p for n, p in _modules().items() if n.startswith("pipeline.report.")
            or n == "pipeline.report"}
    assert "pipeline.report.build" in mods
    uses = {n: u for n, p in mods.items() if (u := _kernel_uses(p))}
    assert uses == {}
    # the finder sees both forms of import
    assert _kernel_uses(PIPELINE / "report_data.py") == ["twmr_core.evaluate_batch",
                                                         "twmr_core.simulate"]


def test_the_report_does_not_reach_the_tuner():
    """Neither pipeline.report nor any pipeline module it imports, at any level, imports
    pipeline.tune: tuning what is missing is the command line's job."""
    mods = _modules()
    graph = {n: _imports(n, p, top_level_only=False) for n, p in mods.items()}
    seen, todo = set(), [n for n in mods if n.startswith("pipeline.report")
                         and n != "pipeline.report_data"]
    while todo:
        n = todo.pop()
        if n not in seen:
            seen.add(n)
            todo += sorted(graph.get(n, ()))
    assert "pipeline.tune" not in seen and "pipeline.report_data" not in seen
    assert "pipeline.tune" in graph["pipeline.cli.report"]  # the walk sees function-level ones
