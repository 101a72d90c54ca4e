"""The one seam to the run-state class: today :class:`pipeline.ga.GAResult` with the two fields
the algorithm interface adds (``algo_state``, ``algorithm``).

When ``pipeline/study/state.py`` (``RunState``) lands, this module's body becomes
``from ..state import RunState, load_checkpoint, save_checkpoint`` and nothing else changes.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.ga import GAResult, save_checkpoint

__all__ = ["RunState", "load_checkpoint", "save_checkpoint"]


@dataclass
class RunState(GAResult):
    """:class:`pipeline.ga.GAResult` plus ``algo_state`` (the algorithm's own checkpoint data,
    plain picklable values) and ``algorithm`` (its registry name)."""

    algo_state: dict = field(default_factory=dict)
    algorithm: str = "ga"


def load_checkpoint(path: str | Path) -> RunState:
    """A :class:`RunState` from a checkpoint written by ``save_checkpoint``."""
    try:
        with open(path, "rb") as fh:
            return RunState.from_state(pickle.load(fh))
    except (pickle.UnpicklingError, EOFError, AttributeError, TypeError, KeyError) as exc:
        raise ValueError(f"{path}: not a readable twmr checkpoint ({exc})") from None
