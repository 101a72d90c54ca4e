"""Command-line flags that replace a top-level key of the experiment file (``--seeds``,
``--controllers``, ``--algorithm``): applied one at a time, so that a value the experiment
rejects is blamed on the flag it came from, not on the TOML file."""

from __future__ import annotations

from ..config import ConfigError, Experiment
from ..errors import UserError


def with_flags(exp: Experiment, flags: dict) -> Experiment:
    """``exp`` with each flag's value in place of its key, in the order of ``flags``.

    Parameters
    ----------
    exp : Experiment — as loaded from its file
    flags : {flag: (key, value)} — e.g. ``{'--seeds': ('seeds', [1, 2])}``; only the flags
        the user gave

    Raises
    ------
    UserError — a value the experiment rejects, named by its flag: '--seeds: seeds[0] must be
        an integer >= 0, got -1'
    """
    for flag, (key, value) in flags.items():
        try:
            exp = exp.with_overrides(**{key: value})
        except ConfigError as exc:
            raise UserError(f"{flag}: {str(exc).removeprefix(f'{exp.source}: ')}") from None
    return exp
