"""The per-sample recursion of the band-limited disturbance, compiled.

:func:`twmr_core.disturbances.band_limited` draws a first-order low-pass filtered noise on the
half-step grid of every scenario: a real-robot tune draws hundreds of them per run (the fitness
draws, the final pick's), 2 x 10,001 samples each. As a Python loop that was about a tenth of
a run, holding the GIL that runs side by side share; here it is a compiled loop that releases
it. Compiled without fastmath: the same IEEE double operations in the same order as on Python
floats (``tests/test_realism.py`` checks the bits).
"""

from __future__ import annotations

from .jitcache import njit


@njit(cache=True, nogil=True, error_model="numpy")
def ar1_inplace(x, a):
    """x[j, c] <- a x[j - 1, c] + x[j, c] for j = 1 .. len - 1, in each column c of the 2-D
    array ``x``, in place (x[0] is the start)."""
    for c in range(x.shape[1]):
        y = x[0, c]
        for j in range(1, x.shape[0]):
            y = a * y + x[j, c]
            x[j, c] = y
