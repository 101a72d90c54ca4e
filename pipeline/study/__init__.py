"""The tuning study: what is optimised (:mod:`.objective`), how (:mod:`.algorithms`) and what a
run leaves behind (:mod:`.state`).

In the spirit of pymoo's Problem / Algorithm / Result:

- :mod:`pipeline.study.objective` — the problem: scenario sets, robust draws, aggregation into the
  objective vector, the divergence flag and the constraint violation of each individual;
- :mod:`pipeline.study.algorithms` — the registry of optimisers, each a ``run(...)`` function
  with one signature;
- :mod:`pipeline.study.state` — :class:`RunState`, the result of a run and what its checkpoint
  holds.

Importing this package imports no numerical library; the submodules do.
"""
