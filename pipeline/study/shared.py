"""What the runs of one batch compute alike, computed once per process.

Every run of a tune draws the same scenario sets (the fitness's perturbed plants and their
disturbances, the final pick's, the validation scenarios; they depend on the experiment, not
on the controller or the seed), packs them into the kernel's arrays, and scores the thesis's
own gains of its controller on them. On the real-robot experiment that was about a fifth of a
run, in Python that holds the GIL the runs side by side share. A :class:`Shared` holds those
values for one batch: the first run that needs one computes it, the others (side by side, or
after it) take it. Each value is what the run would have computed itself, so the tables are
the same.

The values are read, never written (the kernels take the packed arrays as input only). A
:class:`Shared` is not pickled with what it holds: a worker process (a Dask worker) starts from
an empty one and computes its own values there.
"""

from __future__ import annotations

import threading

from twmr_core import pack_scenarios

__all__ = ["Shared"]


class Shared:
    """A thread-safe memo of the batch's common values, each made by the first caller.

    ``get(key, make)`` returns the value stored under ``key``, calling ``make()`` first if there
    is none; a second caller of the same key waits for the first one's value instead of making
    it again. A ``make`` that raises stores nothing (the next caller tries again).
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._key_locks: dict = {}
        self._values: dict = {}

    def get(self, key, make):
        with self._lock:
            if key in self._values:
                return self._values[key]
            key_lock = self._key_locks.setdefault(key, threading.Lock())
        with key_lock:
            with self._lock:
                if key in self._values:
                    return self._values[key]
            value = make()
            with self._lock:
                self._values[key] = value
            return value

    def packed(self, name: str, exp, scenarios):
        """``scenarios(exp)`` in the kernel's layout (:func:`twmr_core.pack_scenarios` on
        ``exp.nominal``), stored under ``name``."""
        return self.get(name, lambda: pack_scenarios(scenarios(exp), exp.nominal))

    def __len__(self) -> int:
        return len(self._values)

    def __getstate__(self) -> dict:
        return {}  # a worker process makes its own values

    def __setstate__(self, state: dict) -> None:
        self.__init__()
