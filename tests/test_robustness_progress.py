"""`twmr robustness`: the readable scenario label of its table, and the plain progress lines it
prints when stderr is not a terminal."""

from __future__ import annotations

import io
import math

import numpy as np
import pandas as pd

from pipeline.config import experiment_from_dict
from pipeline.robustness import TaskKey, _Progress, study
from pipeline.tables import COLUMNS, ROBUSTNESS_COLUMNS
from twmr_core import GENE_NAMES, THESIS_GAINS


def test_robustness_table_labels_its_scenarios():
    exp = experiment_from_dict({
        "name": "t", "controllers": ["afsmc"], "seeds": [1],
        "scenarios": [{"trajectory": "line", "q0": [2.0, 1.0, math.pi / 2], "T": 0.05},
                      {"trajectory": "eight", "q0": [0.0, 0.0, 0.0], "T": 0.05}]}, "t.toml")
    runs = pd.DataFrame([{"controller": "afsmc", "seed": 1, "run_id": "afsmc-s1",
                          **dict(zip(GENE_NAMES["afsmc"], THESIS_GAINS["afsmc"], strict=True))}])
    tab = study(exp, runs, draws=1, seed=0)
    cols = list(tab.columns)
    assert cols == list(ROBUSTNESS_COLUMNS)
    assert cols.index("scenario_label") == cols.index("scenario") + 1
    assert "π" in COLUMNS["scenario_label"].description
    pairs = set(zip(tab["scenario"], tab["scenario_label"], strict=True))
    assert pairs == {("line [2, 1, 1.571]", "line [2, 1, π/2]"),
                     ("eight [0, 0, 0]", "eight [0, 0, 0]")}


class _Pipe(io.StringIO):
    def isatty(self):
        return False


def _lines(n_tasks: int, controllers=("afsmc", "smc")):
    keys = [TaskKey(k, False, False, controllers[k % len(controllers)]) for k in range(n_tasks)]
    info = [{"controller": c, "run_id": f"{c}-s1", "run_fitness": 1.5} for c in controllers]
    out = _Pipe()
    with _Progress(keys, info, enabled=True, stream=out) as bar:
        seen = []
        for k in keys:
            bar.done((k, np.zeros(1)))
            seen.append(len(out.getvalue().splitlines()))
    return out.getvalue().splitlines(), seen


def test_progress_prints_a_line_per_tenth_of_the_tasks_as_they_finish():
    lines, seen = _lines(40)
    counts = [x for x in lines if " tasks done " in x]
    assert [x.split()[2] for x in counts] == [f"{4 * i}/40" for i in range(1, 11)]
    assert counts[0].startswith("twmr robustness: 4/40 tasks done (10 %), ")
    assert counts[0].endswith(" s")
    # the first line appears after the 4th task, long before the last one
    assert seen[2] == 0 and seen[3] == 1
    runs = [x for x in lines if "done: run fitness" in x]
    assert [x.split()[2] for x in runs] == ["afsmc-s1", "smc-s1"]
    assert lines[-1] == runs[-1]  # the summary lines come last, with their own elapsed time
    elapsed = [float(x.rsplit(", ", 1)[1].removesuffix(" s")) for x in lines]
    assert elapsed == sorted(elapsed)


def test_progress_with_few_tasks_counts_each_and_is_silent_when_disabled():
    lines, _ = _lines(3)
    assert [x.split()[2] for x in lines if " tasks done " in x] == ["1/3", "2/3", "3/3"]
    out = _Pipe()
    key = TaskKey(0, False, False, "afsmc")
    with _Progress([key], [], enabled=False, stream=out) as bar:
        bar.done((key, None))
    assert out.getvalue() == ""
