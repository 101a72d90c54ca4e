"""`twmr bench`: the rows it picks by name."""

from __future__ import annotations

import pytest

from pipeline.bench import (
    POP_ONE_THREAD,
    POP_TWO_PROCESSES,
    POP_TWO_THREADS,
    fastest_two_core_split,
)


def test_the_fastest_two_core_split_is_picked_by_its_key():
    # one thread is never a 2-core split, even when a loaded machine makes it the fastest
    times = {POP_ONE_THREAD: 0.001, POP_TWO_THREADS: 0.004, POP_TWO_PROCESSES: 0.003}
    assert fastest_two_core_split(times) == POP_TWO_PROCESSES
    times[POP_TWO_THREADS] = 0.002
    assert fastest_two_core_split(times) == POP_TWO_THREADS
    # a label the section does not write is a KeyError, not silently skipped
    with pytest.raises(KeyError):
        fastest_two_core_split({POP_ONE_THREAD: 0.001, POP_TWO_THREADS: 0.002})


def test_an_unknown_section_is_refused(tmp_path):
    from pipeline.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["bench", "--sections", "compile", "nosuch", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert not (tmp_path / "bench.parquet").exists()


@pytest.mark.slow
def test_the_compile_section_alone_writes_its_rows_with_cpu_time(tmp_path):
    import pandas as pd

    from pipeline.cli import main
    from pipeline.storage import read_meta

    assert main(["bench", "--sections", "compile", "--out", str(tmp_path)]) == 0
    df = pd.read_parquet(tmp_path / "bench.parquet")
    assert set(df["section"]) == {"compile"}
    whole = df.set_index("item").loc["whole process, cold / cached"]
    assert whole["target"] == 10.0 and whole["met"] == (whole["ratio"] <= 10.0)
    cpu = df.set_index("item").loc["whole process, cold / cached, CPU time"]
    assert cpu["value"] > 0 and cpu["baseline"] > 0
    assert read_meta(tmp_path / "bench.parquet")["sections"] == ["compile"]
