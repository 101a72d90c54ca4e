"""The one run loop every algorithm shares, and the callbacks that watch it.

An algorithm object (:mod:`pipeline.study.algorithms`) starts a run with
``algorithm.start(problem, seed, state)`` and gets a *runner*:

- ``initial() -> RunState`` — the first generation (generation 0), evaluated;
- ``step(state)`` — one more generation, recorded in ``state`` (``state.gen`` advanced);
- ``done(state) -> bool`` — the run's budget is spent;
- ``sync(state)`` — store the runner's generators in ``state`` (so that a checkpoint of it
  continues bit for bit);
- ``postfix(state) -> str`` — a few words for a progress bar;
- ``counts_first`` — whether generation 0 is a step of the progress bar (the ask/tell tuners
  spend their budget from the first batch on; the GAs count the generations after it).

Given a ``state`` (a checkpoint's), ``start`` continues from it instead: its generators are
restored from the state. :func:`run_algorithm` is the loop: resume (from the first callback
that :meth:`Callback.restore` s a state), one generation at a time, ``stop_after``, the wall
time, and the callbacks after every generation. Files are written only by a callback that is
asked to (:class:`Checkpoint`).
"""

from __future__ import annotations

import time
from pathlib import Path

from ..errors import UserError
from .state import CheckpointWriter, RunState, load_checkpoint


def identity(state: RunState) -> tuple:
    """What a checkpoint must match to be continued: (algorithm, controller, seed, run_key)."""
    return (state.algorithm, state.controller, state.seed, state.run_key)


class Callback:
    """Hooks of a run (every one optional), as pymoo's and Optuna's callbacks.

    - ``restore(identity) -> RunState | None``: a state to continue from;
    - ``on_start(runner, state, resumed)``: after the first generation, or after resuming;
    - ``on_generation(runner, state)``: after every generation (generation 0 included);
    - ``on_end(runner, state)``: when the loop returns (finished or stopped);
    - ``on_exit()``: last, whenever the loop is left, by a return or by an exception (a
      cancelled batch, Ctrl-C): finish what the callback left under way.
    """

    def restore(self, identity: tuple) -> RunState | None:
        return None

    def on_start(self, runner, state: RunState, resumed: bool) -> None:
        pass

    def on_generation(self, runner, state: RunState) -> None:
        pass

    def on_end(self, runner, state: RunState) -> None:
        pass

    def on_exit(self) -> None:
        pass


def check_identity(state: RunState, identity_: tuple, path) -> RunState:
    """``state`` (read from the checkpoint ``path``) when it is a state of the run
    ``identity_``.

    Raises
    ------
    UserError — it belongs to another run or config
    """
    found = identity(state)
    if found != identity_:
        raise UserError(f"{path}: the checkpoint belongs to another run or config "
                        f"({', '.join(map(str, found))}); run without --resume to start "
                        "again")
    return state


class Checkpoint(Callback):
    """Write the run's state to ``path`` after every generation (atomically), and, with
    ``resume``, continue from it when it exists.

    The file is written in a thread of its own (:class:`pipeline.study.state.CheckpointWriter`)
    while the run goes on; when the loop is left, by a return or an exception, the last
    generation's checkpoint is on disk.

    Raises (from the run)
    ---------------------
    UserError — the checkpoint at ``path`` belongs to another run or config
    OSError — writing it failed (at the generation after, or at the end)
    """

    def __init__(self, path: str | Path, resume: bool = False):
        self.path, self.resume = Path(path), resume
        self._writer = CheckpointWriter(self.path)

    def restore(self, identity_: tuple) -> RunState | None:
        if not (self.resume and self.path.exists()):
            return None
        return check_identity(load_checkpoint(self.path), identity_, self.path)

    def on_generation(self, runner, state: RunState) -> None:
        self._writer.put(state.to_state())

    def on_end(self, runner, state: RunState) -> None:
        self._writer.flush()

    def on_exit(self) -> None:
        self._writer.close()


class Progress(Callback):
    """Advance a tqdm-like ``bar`` (``update``, ``set_postfix_str``) with the generations."""

    def __init__(self, bar):
        self.bar = bar

    def on_start(self, runner, state: RunState, resumed: bool) -> None:
        if resumed:  # the generations already done
            self.bar.update(state.gen + (1 if runner.counts_first else 0))

    def on_generation(self, runner, state: RunState) -> None:
        if state.gen > 0 or runner.counts_first:
            self.bar.update(1)
        self.bar.set_postfix_str(runner.postfix(state))


class History(Callback):
    """Keep each generation's record (``state.logbook``'s last entry) in :attr:`records`; a
    small example of a callback that needs no file."""

    def __init__(self):
        self.records = []

    def on_generation(self, runner, state: RunState) -> None:
        self.records.append(dict(state.logbook[-1]))


def run_algorithm(algorithm, problem, seed: int, *, callbacks=(),
                  stop_after: int | None = None) -> RunState:
    """Run (or resume) one run of ``algorithm`` on ``problem`` from ``seed``.

    Parameters
    ----------
    algorithm : an algorithm object of :mod:`pipeline.study.algorithms` (``name``,
        ``start(problem, seed, state)``)
    problem : pipeline.study.problem.Problem
    seed : int
    callbacks : sequence of :class:`Callback` — called in order; the first that restores a
        state is continued from
    stop_after : int, optional — stop after this generation (0: the first); an interruption

    Returns
    -------
    RunState — ``finished`` is False only when ``stop_after`` stopped it early
    """
    try:
        state = _loop(algorithm, problem, seed, callbacks, stop_after)
    except BaseException as exc:  # the run's own error (or an interruption) is the one raised
        error = _exit_all(callbacks)
        if error is not None:
            exc.add_note(f"and at the run's exit: {type(error).__name__}: {error}")
        raise
    error = _exit_all(callbacks)
    if error is not None:
        raise error
    return state


def _exit_all(callbacks) -> Exception | None:
    """Every callback's ``on_exit``, even when one of them raises; the first error, if any."""
    errors = []
    for cb in callbacks:
        try:
            getattr(cb, "on_exit", _nothing)()
        except Exception as exc:
            errors.append(exc)
    return errors[0] if errors else None


def _nothing() -> None:
    pass


def _loop(algorithm, problem, seed: int, callbacks, stop_after: int | None) -> RunState:
    t_start = time.perf_counter()
    want = (algorithm.name, problem.controller, seed, problem.run_key)
    state = None
    for cb in callbacks:
        state = cb.restore(want)
        if state is not None:
            break
    runner = algorithm.start(problem, seed, state)
    if state is not None:
        for cb in callbacks:
            cb.on_start(runner, state, True)
        if state.finished:
            return state
        wall0 = state.wall_s
    else:
        wall0 = 0.0

    def after_generation():
        state.finished = runner.done(state)
        runner.sync(state)
        state.wall_s = wall0 + (time.perf_counter() - t_start)
        for cb in callbacks:
            cb.on_generation(runner, state)

    if state is None:
        state = runner.initial()
        after_generation()
        for cb in callbacks:
            cb.on_start(runner, state, False)
    while not runner.done(state):
        if stop_after is not None and state.gen >= stop_after:
            break
        runner.step(state)
        after_generation()
    for cb in callbacks:
        cb.on_end(runner, state)
    return state


def legacy_callbacks(checkpoint=None, resume: bool = False, progress=None) -> list:
    """The callbacks of the ``run(...)`` contract's keywords (a checkpoint path, ``resume``,
    a tqdm-like bar)."""
    out = []
    if checkpoint is not None:
        out.append(Checkpoint(checkpoint, resume))
    if progress is not None:
        out.append(Progress(progress))
    return out
