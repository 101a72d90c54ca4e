"""Paths in the experiment file: built-ins with parameters, waypoint splines timed within limits,
recorded trajectories with their own timing, and the errors on bad paths."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from pipeline.config import ConfigError, experiment_from_dict, load_experiment
from twmr_core.references import R_TH, R_V, R_W, R_X, R_Y, Path, circle, eight, line
from twmr_core.splines import PathError, recorded_path, reference_limits, waypoint_path

ROOM = [[0.0, 0.0], [0.5, 0.0], [1.0, 0.25], [1.2, 0.7], [1.0, 1.15], [0.5, 1.3], [0.0, 1.1],
        [-0.2, 0.6]]
LIMITS = {"v_max": 0.22, "a_max": 0.5, "omega_max": 2.84, "a_lat": 0.5}


def _exp(path: dict, trajectory: str = "waypoints", **scenario) -> object:
    sc = {"trajectory": trajectory, "path": path, **scenario}
    return experiment_from_dict({"name": "p", "scenarios": [sc]}, "p.toml")


def _positions(path, t):
    x, _, _, y, _, _ = path.func(t)
    return np.stack([x, y], axis=-1)


# -- built-ins ---------------------------------------------------------------------------------

def _thesis_line(t):
    z = np.zeros_like(t)
    return t, 1.0 + z, z, 2.0 * t, 2.0 + z, z


def _thesis_eight(t):
    sx, cx, sy, cy = np.sin(t / 5), np.cos(t / 5), np.sin(t / 10), np.cos(t / 10)
    return -5 * sx, -cx, sx / 5, 10 * sy, cy, -sy / 10


def _origin_circle(t):
    s, c = np.sin(0.5 * t), np.cos(0.5 * t)
    return 2 * s, 2 * 0.5 * c, -2 * 0.5**2 * s, 2 * (1 - c), 2 * 0.5 * s, 2 * 0.5**2 * c


@pytest.mark.parametrize("builtin, formula", [(line, _thesis_line), (eight, _thesis_eight),
                                              (circle, _origin_circle)])
def test_builtins_by_default_are_the_thesis_formulas_bit_for_bit(builtin, formula):
    t = np.arange(5001) * 1e-3
    assert np.array_equal(builtin().sample(t), Path("x", formula).sample(t))


def test_the_thesis_hash_is_unchanged():
    assert load_experiment("experiments/thesis.toml").config_hash() == "6087582e289b"


def test_restated_defaults_stay_out_of_the_canonical_config():
    base = experiment_from_dict({"name": "p", "scenarios": [{"trajectory": "circle"}]}, "p.toml")
    same = _exp({"radius": 2.0, "rate": 0.5, "centre": [0.0, 2.0]}, "circle")
    assert "path" not in same.to_dict()["scenarios"][0]
    assert same.config_hash() == base.config_hash()
    other = _exp({"radius": 1.0}, "circle")
    assert other.to_dict()["scenarios"][0]["path"] == {"radius": 1.0}
    assert other.config_hash() != base.config_hash()


def test_builtin_parameters_shape_the_reference():
    r = _exp({"radius": 1.0, "rate": -0.25, "centre": [3.0, 4.0]}, "circle").scenarios[0]
    ref = r.build().reference()
    assert np.allclose(np.hypot(ref[:, R_X] - 3.0, ref[:, R_Y] - 4.0), 1.0)
    assert np.allclose(ref[:, R_W], -0.25) and np.allclose(ref[:, R_V], 0.25)
    ln = _exp({"direction": [0.0, 1.0], "speed": 0.5, "start": [1.0, 2.0]}, "line")
    ref = ln.scenarios[0].build().reference()
    assert np.allclose(ref[:, R_X], 1.0) and np.allclose(ref[:, R_V], 0.5)
    e8 = _exp({"size": [1.0, 2.0], "period": 8.0}, "eight", T=8.0)
    ref = e8.scenarios[0].build().reference()
    assert ref[:, R_X].max() == pytest.approx(1.0, abs=1e-4)
    assert ref[:, R_Y].max() == pytest.approx(2.0, abs=1e-4)
    assert np.allclose(ref[-1, [R_X, R_Y]], 0.0, atol=1e-12)  # back at the start after a period


# -- waypoints ---------------------------------------------------------------------------------

def test_waypoint_spline_passes_through_its_waypoints():
    path = waypoint_path(ROOM, LIMITS)
    p = _positions(path, np.linspace(0.0, path.duration, 200_001))
    for w in ROOM:
        assert np.min(np.hypot(p[:, 0] - w[0], p[:, 1] - w[1])) <= 1e-3


def test_waypoint_speed_and_turn_rate_agree_with_finite_differences():
    path = waypoint_path(ROOM, LIMITS)
    h = 3e-4
    t = np.arange(2 * h, path.duration - 2 * h, 0.005)

    def vel(tt):
        return (_positions(path, tt + h) - _positions(path, tt - h)) / (2 * h)

    def heading(tt):
        v = vel(tt)
        return np.unwrap(np.arctan2(v[:, 1], v[:, 0]))

    ref = path.sample(t)
    v_fd = np.hypot(*vel(t).T)
    w_fd = (heading(t + h) - heading(t - h)) / (2 * h)
    assert np.max(np.abs(v_fd - ref[:, R_V])) <= 1e-6 * np.max(ref[:, R_V])
    assert np.max(np.abs(w_fd - ref[:, R_W])) <= 1e-6 * np.max(np.abs(ref[:, R_W]))


@pytest.mark.parametrize("limits", [LIMITS, {"v_max": 1.0, "a_max": 0.2, "omega_max": 0.6,
                                             "a_lat": 0.3}])
def test_waypoint_reference_stays_within_its_limits(limits):
    path = waypoint_path(ROOM, limits)
    peaks = reference_limits(path, np.linspace(0.0, path.duration, 100_001))
    for k, lim in limits.items():
        assert peaks[k][0] <= lim * (1 + 1e-9), k
    # a binding limit: the lateral one on the second set (1 m/s is never reached)
    assert max(peaks[k][0] / limits[k] for k in limits) > 0.9


def test_a_waypoint_path_pickles_and_samples_the_same():
    exp = _exp({"points": ROOM, "v_max": 0.22})
    sc = exp.scenarios[0].build(plant=exp.plant)
    again = pickle.loads(pickle.dumps(sc))
    assert np.array_equal(again.reference(), sc.reference())
    assert exp.scenarios[0].T <= exp.scenarios[0].reference.duration


def test_a_waypoint_experiment_round_trips_through_its_canonical_form():
    exp = _exp({"points": ROOM, "v_max": 0.22})
    d = exp.to_dict()
    assert set(d["scenarios"][0]["path"]) == {"points", "v_max"}  # derived limits left out
    again = experiment_from_dict(d, "p.toml")
    assert again.config_hash() == exp.config_hash()
    assert np.array_equal(again.scenarios[0].build().reference(),
                          exp.scenarios[0].build().reference())


def test_the_derived_limits_follow_the_robot():
    exp = experiment_from_dict({"name": "p", "robot": {"nominal": {"m": 10.0, "r": 0.1,
                                                                   "L": 0.2}},
                                "scenarios": [{"trajectory": "waypoints",
                                               "path": {"points": ROOM, "v_max": 0.5}}]},
                               "p.toml")
    lim = dict(exp.scenarios[0].reference.limits)
    assert lim["a_max"] == pytest.approx(20.45 / (0.1 * 10.0))
    assert lim["omega_max"] == pytest.approx(0.5 / 0.2)


# -- recorded trajectories ---------------------------------------------------------------------

def _recorded(builtin, T=5.0, step=0.01):
    t = np.round(np.arange(0.0, T + step / 2, step), 12)
    x, _, _, y, _, _ = builtin.func(t)
    return recorded_path(np.c_[t, x, y])


def test_a_recorded_thesis_line_gives_the_line():
    rec = _recorded(line())
    t = np.linspace(0.0, 5.0, 50_001)
    a, b = line().sample(t), rec.sample(t)
    for col in (R_X, R_Y, R_TH, R_V):
        assert np.max(np.abs(a[:, col] - b[:, col])) <= 1e-9 * max(np.max(np.abs(a[:, col])), 1)
    assert np.max(np.abs(b[:, R_W])) <= 1e-9


def test_a_recorded_eight_gives_the_eight_ends_included():
    rec = _recorded(eight())
    t = np.linspace(0.0, 5.0, 50_001)
    a, b = eight().sample(t), rec.sample(t)
    for col, tol in ((R_X, 1e-6), (R_Y, 1e-6), (R_V, 1e-6), (R_W, 1e-4)):
        err = np.abs(a[:, col] - b[:, col]) / np.max(np.abs(a[:, col]))
        assert np.max(err) <= tol, col
        assert err[0] <= tol and err[-1] <= tol


def test_a_recorded_trajectory_over_its_limit_names_the_row():
    with pytest.raises(PathError) as exc:
        t = np.arange(0.0, 1.0, 0.1)
        recorded_path(np.c_[t, t * t, 0.1 * t], {"v_max": 1.0})
    assert exc.value.index >= 4 and "v_max" in exc.value.detail


# -- bad paths ---------------------------------------------------------------------------------

@pytest.mark.parametrize("path, where, what", [
    ({"points": [[0, 0], [1, 0]], "v_max": 1.0}, "points[1]", "at least 3"),
    ({"points": [[0, 0], [1, 0], [1, 0], [2, 1]], "v_max": 1.0}, "points[2]", "repeats"),
    ({"points": [[0, 0], [1, 0], [0, 0.01], [-1, 0.5]], "v_max": 1.0}, "points[1]", "cusp"),
    ({"points": [[0, 0], [1, 0], [2, float("nan")]], "v_max": 1.0}, "points[2]", "not finite"),
    ({"points": [[0, 0], [1], [2, 1]], "v_max": 1.0}, "points[1]", "needs 2 numbers"),
    ({"points": [[0, 0], [1, 0], [2, 1]]}, "path.v_max", "missing"),
])
def test_a_bad_waypoint_path_names_the_waypoint(path, where, what):
    with pytest.raises(ConfigError) as exc:
        _exp(path)
    msg = str(exc.value)
    assert where in msg and what in msg and "\n" not in msg


def test_a_bad_recorded_trajectory_names_the_sample():
    rows = [[0.0, 0, 0], [0.1, 1, 0], [0.2, 2, 0], [0.2, 3, 0], [0.4, 4, 0], [0.5, 5, 0]]
    with pytest.raises(ConfigError, match=r"samples\[3\]: t = 0.2 s does not increase"):
        _exp({"samples": rows}, "recorded")
    stop = [[0.1 * i, float(min(i, 3)), 0.0] for i in range(7)]
    with pytest.raises(ConfigError, match=r"samples\[4\]: repeats"):
        _exp({"samples": stop}, "recorded")
    with pytest.raises(ConfigError, match="longer than its path"):
        _exp({"samples": [[0.1 * i, float(i), 0.0] for i in range(7)]}, "recorded", T=1.0)


def _write(tmp_path, csv: str, trajectory="waypoints", extra=""):
    (tmp_path / "p.csv").write_text(csv)
    toml = tmp_path / "e.toml"
    toml.write_text(f'name = "e"\n[[scenarios]]\ntrajectory = "{trajectory}"\n'
                    f'[scenarios.path]\nfile = "p.csv"\n{extra}')
    return toml


@pytest.mark.parametrize("csv, what", [
    ("x,y\n0,0\n1,0\n1,0\n2,1\n", "p.csv line 4: repeats"),
    ("# a comment\nx,y\n0,0\n1,0\n2,zz\n", "line 5: y = 'zz' is not a number"),
    ("x,y\n0,0\n1,0\n2,inf\n", "line 4: y = inf is not finite"),
    ("x,z\n0,0\n", "lacks the column y"),
    ("x,y\n0,0\n1\n", "line 3: 1 values"),
    ("", "the file is empty"),
])
def test_a_bad_path_file_names_its_line(tmp_path, csv, what):
    with pytest.raises(ConfigError) as exc:
        load_experiment(_write(tmp_path, csv, extra="v_max = 1.0\n"))
    assert what in str(exc.value)


def test_a_path_file_is_read_relative_to_the_experiment(tmp_path):
    csv = "x,y\n" + "\n".join(f"{x},{y}" for x, y in ROOM) + "\n"
    exp = load_experiment(_write(tmp_path, csv, extra="v_max = 0.22\n"))
    assert exp.to_dict()["scenarios"][0]["path"]["points"] == [[float(a) for a in p]
                                                               for p in ROOM]
    inline = _exp({"points": ROOM, "v_max": 0.22})
    assert np.array_equal(exp.scenarios[0].build().reference(),
                          inline.scenarios[0].build().reference())
    # q0 left out: the reference's start pose
    start = inline.scenarios[0].build().reference()[0]
    assert exp.scenarios[0].q0 == pytest.approx((start[R_X], start[R_Y], start[R_TH]))


def test_a_path_file_saved_with_a_byte_order_mark_reads_as_without(tmp_path):
    """Spreadsheets write "CSV UTF-8" with a BOM before the header."""
    csv = "x,y\n" + "\n".join(f"{x},{y}" for x, y in ROOM) + "\n"
    plain = load_experiment(_write(tmp_path, csv, extra="v_max = 0.22\n"))
    (tmp_path / "p.csv").write_bytes(b"\xef\xbb\xbf" + csv.encode())
    bom = load_experiment(tmp_path / "e.toml")
    assert bom.to_dict() == plain.to_dict() and bom.config_hash() == plain.config_hash()


def test_the_turtlebot_experiment_loads_and_its_path_keeps_the_datasheet_limits():
    exp = load_experiment("experiments/turtlebot3_burger.toml")
    sc = exp.scenarios[0]
    ref = sc.build(plant=exp.plant).reference()
    assert np.max(ref[:, R_V]) <= 0.22 * (1 + 1e-9)
    assert np.max(np.abs(ref[:, R_W])) <= 2.84
    assert exp.nominal.L == 0.080 and exp.plant.tau_max == 1.4


@pytest.mark.parametrize("trajectory, path, says", [
    ("circle", {"radius": -1.0}, "scenarios[0].path: circle radius must be a finite number > 0"),
    ("circle", {"rate": 0.0}, "circle rate must be a finite non-zero number"),
    ("line", {"direction": [0.0, 0.0]}, "line direction must be a finite non-zero vector"),
    ("eight", {"period": -2.0}, "eight period must be a finite number > 0"),
    ("line", {"radius": 1.0}, "unknown key scenarios[0].path.radius (allowed: direction, speed"),
])
def test_a_bad_builtin_parameter_is_one_line_naming_the_key(trajectory, path, says):
    with pytest.raises(ConfigError) as exc:
        _exp(path, trajectory)
    assert says in str(exc.value) and "\n" not in str(exc.value)
