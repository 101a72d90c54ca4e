"""Value semantics of the parameter objects: ControllerOptions' arrays are read-only and take
part in == and hash; DisturbanceSpec is typed, validated and keeps its canonical mapping."""

import dataclasses
import pickle

import numpy as np
import pytest

from twmr_core import ControllerOptions, DisturbanceSpec, make_disturbance
from twmr_core.disturbances import sinusoid, step
from twmr_core.params import TABLE_4_1


def test_controller_options_compare_and_hash_their_arrays():
    other_mf = TABLE_4_1 * 1.1
    other_b0 = np.full((2, 7), 0.5)
    base = ControllerOptions()
    assert base == ControllerOptions() and hash(base) == hash(ControllerOptions())
    assert ControllerOptions(membership=other_mf) != base
    assert ControllerOptions(beta0=other_b0) != base
    assert ControllerOptions(membership=other_mf) == ControllerOptions(membership=other_mf.copy())
    assert len({base, ControllerOptions(), ControllerOptions(beta0=other_b0)}) == 2
    assert dataclasses.replace(base, alpha=0.3) != base
    again = pickle.loads(pickle.dumps(ControllerOptions(membership=other_mf)))
    assert again == ControllerOptions(membership=other_mf)


def test_controller_options_arrays_are_read_only_copies():
    mf = TABLE_4_1.copy()
    opts = ControllerOptions(membership=mf)
    with pytest.raises(ValueError, match="read-only"):
        opts.membership[0, 0, 1] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        opts.beta0[0, 0] = 1.0
    mf[1, 3, 1] = 0.01  # the caller's array stays theirs and writable
    assert mf.flags.writeable and opts.membership[1, 3, 1] == TABLE_4_1[1, 3, 1]


def test_disturbance_spec_is_typed_and_builds_the_arrays():
    n, dt = 200, 1e-3
    assert make_disturbance(None, n, dt) is None
    assert make_disturbance(DisturbanceSpec(), n, dt) is None
    s = DisturbanceSpec("step", amplitude=[3, 0.5], t0=0.05)
    assert s.amplitude == (3.0, 0.5)
    np.testing.assert_array_equal(make_disturbance(s, n, dt), step(n, dt, (3.0, 0.5), 0.05))
    w = DisturbanceSpec("sinusoid", amplitude=(1.0, 2.0), freq=3.0, phase=0.2)
    np.testing.assert_array_equal(make_disturbance(w, n, dt),
                                  sinusoid(n, dt, (1.0, 2.0), 3.0, 0.2))
    r = DisturbanceSpec("random", std=(1.0, 0.1))
    with pytest.raises(ValueError, match="Generator"):
        make_disturbance(r, n, dt)
    a = make_disturbance(r, n, dt, np.random.default_rng(3))
    assert a.shape == (2 * n + 1, 2) and np.std(a[:, 0]) > 0.0
    half = r.scaled(0.5)
    assert half.std == (0.5, 0.05) and half.kind == "random"
    np.testing.assert_allclose(make_disturbance(half, n, dt, np.random.default_rng(3)), 0.5 * a)


def test_disturbance_spec_canonical_mapping():
    assert DisturbanceSpec().as_dict() == {"kind": "none", "amplitude": [0.0, 0.0], "t0": 1.0,
                                           "freq": 1.0, "phase": 0.0, "std": [0.0, 0.0],
                                           "cutoff": 2.0}
    s = DisturbanceSpec("step", amplitude=(2.0, 1.0))
    assert DisturbanceSpec(**s.as_dict()) == s


@pytest.mark.parametrize("kwargs,match", [
    ({"kind": "gust"}, "unknown disturbance kind"),
    ({"amplitude": (1.0,)}, "amplitude must be 2 finite"),
    ({"std": (float("nan"), 0.0)}, "std must be 2 finite"),
    ({"std": (-1.0, 0.0)}, "std >= 0"),
    ({"cutoff": 0.0}, "cutoff > 0"),
    ({"t0": float("inf")}, "t0 must be finite"),
])
def test_disturbance_spec_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DisturbanceSpec(**kwargs)
