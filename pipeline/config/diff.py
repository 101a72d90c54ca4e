"""The keys in which two canonical configs differ, for messages that must say what changed (a
tune refusing to replace the results of another configuration)."""

from __future__ import annotations

_MISSING = object()
_SHORT = 40  # [characters] both values of a key are shown when each prints within this


def _show(v) -> str:
    return "(none)" if v is _MISSING else repr(v) if isinstance(v, str) else str(v)


def _walk(old, new, key: str, out: list) -> None:
    if isinstance(old, dict) and isinstance(new, dict):
        for k in list(old) + [k for k in new if k not in old]:
            _walk(old.get(k, _MISSING), new.get(k, _MISSING), f"{key}.{k}" if key else k, out)
    elif old != new:
        a, b = _show(old), _show(new)
        out.append(f"{key} ({a} -> {b})" if max(len(a), len(b)) <= _SHORT else key)


def config_diff(old: dict, new: dict) -> list[str]:
    """Where canonical config ``new`` differs from ``old``, one dotted key per difference.

    Parameters
    ----------
    old, new : dict — canonical configs (:meth:`pipeline.config.Experiment.to_dict`, as stored
        in a table's metadata)

    Returns
    -------
    list of str — in ``old``'s key order, then the keys only ``new`` has; each key with both
    values when they are short, e.g. ``['ga.population (30 -> 8)', 'seeds ([1, 2] -> [1])']``,
    a long value (a list of scenarios) by its key alone; a key only one side has shows
    ``(none)`` on the other. Empty when they are equal.
    """
    out: list[str] = []
    _walk(old, new, "", out)
    return out
