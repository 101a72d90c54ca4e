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
