"""The fast kernel's SIMD loops for the options that know the actuator (SPEC §5, §7 step 2b).

``_command_limits`` applies the velocity-command limits between the kinematic law and
``fast._control``; ``_adapt_guard`` applies the AFSMC adaptation's freeze and box after
``_control`` has set the wheels' torque-limit directions. :func:`.blocks._run_block` calls each
only where its option is on, so that with every option off the fast kernel runs the very loops
(and floating-point operations) it runs without them. Both are compiled without FMA
contraction, like ``_control``: they add, compare and select, and must give the reference
kernel's values bit for bit.
"""

from __future__ import annotations

from ..controllers import adapt_guard, command_limit, limit_direction
from .fast import (
    _FM_CONTROL,
    BLOCK,
    CP_BMAX,
    CP_BMIN,
    CP_DVMAX,
    CP_DWMAX,
    CP_FREEZE,
    CP_NL,
    CP_VMAX,
    CP_WMAX,
    IN_KERNEL,
    W_B1,
    W_B2,
    W_CV,
    W_CW,
    W_SL,
    W_SR,
    W_V,
    W_VC,
    W_W,
    W_WC,
)
from .jitcache import njit


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM_CONTROL, **IN_KERNEL)
def _command_limits(mi, mo, cp, first):
    """Step 2b for every lane: limit this step's command (rows W_VC, W_WC of ``mo``) against the
    previous limited one (the same rows of ``mi``; the measured speeds at k = 0), and record the
    direction in which each limit acted in rows W_CV, W_CW."""
    B = BLOCK
    nl = int(cp[CP_NL])
    v_max, w_max, dv_max, dw_max = cp[CP_VMAX], cp[CP_WMAX], cp[CP_DVMAX], cp[CP_DWMAX]
    for i in range(nl):
        v_raw = mo[W_VC * B + i]
        w_raw = mo[W_WC * B + i]
        v_c = command_limit(v_raw, mi[W_V * B + i] if first else mi[W_VC * B + i], dv_max,
                            v_max)
        w_c = command_limit(w_raw, mi[W_W * B + i] if first else mi[W_WC * B + i], dw_max,
                            w_max)
        mo[W_VC * B + i] = v_c
        mo[W_WC * B + i] = w_c
        mo[W_CV * B + i] = limit_direction(v_raw, v_c)
        mo[W_CW * B + i] = limit_direction(w_raw, w_c)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM_CONTROL, **IN_KERNEL)
def _adapt_guard(mi, mo, cp):
    """Step 4b for every lane (AFSMC): undo the rule-weight updates of ``_law_afsmc`` (beta-hat
    after them in ``mo``, before them in ``mi``) that push a command into an acting limit, then
    clip every weight to the box (``controllers.adapt_guard``)."""
    B = BLOCK
    nl = int(cp[CP_NL])
    freeze = cp[CP_FREEZE] > 0.5
    lo, hi = cp[CP_BMIN], cp[CP_BMAX]
    for j in range(7):  # the lanes innermost, so that the loop over them vectorises
        for i in range(nl):
            s_r = mo[W_SR * B + i] if freeze else 0.0
            s_l = mo[W_SL * B + i] if freeze else 0.0
            cv = mo[W_CV * B + i] if freeze else 0.0
            cw = mo[W_CW * B + i] if freeze else 0.0
            r1 = (W_B1 + j) * B + i
            r2 = (W_B2 + j) * B + i
            mo[r1] = adapt_guard(mo[r1], mi[r1], cv, s_r + s_l, lo, hi)
            mo[r2] = adapt_guard(mo[r2], mi[r2], cw, s_r - s_l, lo, hi)
