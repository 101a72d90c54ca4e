"""The two jitted implementations of the SPEC §7 closed loop.

- :mod:`.reference`: ``_run``, one individual on one scenario, optional logging; the definition.
- :mod:`.fast`: the SIMD step loops over blocks of individuals, agreeing with it to rounding;
  :mod:`.blocks` drives them over a block, a scenario and a batch.
- :mod:`.libm`: the branch-free sine, cosine and exponential of the fast kernel.
- :mod:`.filters`: the compiled recursion of the band-limited disturbance
  (:func:`twmr_core.disturbances.band_limited`).
- :mod:`.jitcache`: the ``njit`` of every twmr_core kernel, whose on-disk cache entries are
  keyed by all the sources the jitted code depends on.

The SPEC §7 algebra both kernels share is in :mod:`twmr_core.controllers` (the control laws)
and :mod:`twmr_core.metrics` (divergence test, run metrics).
"""
