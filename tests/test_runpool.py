"""The run pool: how workers are shared between runs, results in the batch's order, and a
batch that stops at a generation boundary when one of its runs fails."""

from __future__ import annotations

import threading
import time

import pytest

from pipeline.runpool import Cancelled, RunPool, StopWhenSet, split_jobs


@pytest.mark.parametrize("n_jobs, n_runs, want", [
    (2, 10, (2, 1)), (2, 1, (1, 2)), (4, 2, (2, 2)), (1, 5, (1, 1)), (3, 2, (2, 1)),
    (8, 3, (3, 2)),
])
def test_runs_take_the_workers_first(n_jobs, n_runs, want):
    assert split_jobs(n_jobs, n_runs) == want


def _slow_square(i):
    time.sleep(0.02 * (5 - i))  # the later runs end first
    return i * i


def test_results_come_back_in_the_batch_order_whatever_ends_first():
    with RunPool(2, "threading") as pool:
        futures = [pool.submit(_slow_square, i) for i in range(5)]
        assert list(pool.in_order(futures)) == [0, 1, 4, 9, 16]


def test_an_error_cancels_the_rest_and_stops_the_running_runs_at_a_generation():
    started, stopped = threading.Event(), []

    def run(i, stop: StopWhenSet):
        if i == 0:
            started.wait(5)
            raise ValueError("run 0 failed")
        started.set()
        try:
            for _ in range(500):  # 500 "generations" of 10 ms
                time.sleep(0.01)
                stop.on_generation(None, None)
        except Cancelled:
            stopped.append(i)
            raise
        return i

    with pytest.raises(ValueError, match="run 0 failed"):
        with RunPool(2, "threading") as pool:
            stop = StopWhenSet(pool.cancel)
            futures = [pool.submit(run, i, stop) for i in range(4)]
            list(pool.in_order(futures))
    assert 1 in stopped  # the run beside the failed one stopped early
    for f in futures[1:]:  # and no other ran to its end: stopped, or never started
        assert f.cancelled() or isinstance(f.exception(), Cancelled)


def test_the_last_run_of_a_batch_splits_over_the_workers_the_others_left():
    with RunPool(2, "threading") as pool:
        release, both = threading.Event(), threading.Barrier(2)
        waiting = [pool.submit(release.wait, 5) for _ in range(3)]  # the third waits
        assert pool.share(1) == 1
        release.set()
        assert all(f.result() for f in waiting)

        def pair():
            both.wait(5)
            share = pool.share(1)  # two runs, none waiting: one thread each
            both.wait(5)
            return share

        assert [f.result() for f in [pool.submit(pair), pool.submit(pair)]] == [1, 1]
        assert pool.submit(pool.share, 1).result() == 2  # alone: both workers
