"""Preview a scenario's reference path before tuning on it.

Prints the path's length [m], duration [s], peak speed |v_r| [m/s] and peak turn rate
|omega_r| [rad/s], sampled on the scenario's own time grid (t = k dt up to T), and the limits
its timing keeps. With --out, draws x-y (the start pose and the direction of travel marked)
and v_r, omega_r over time with those limits.

The limits shown are those of a waypoint path (stated or derived, experiments/README.md) or of
a recorded trajectory, and the controller's command limits (cmd_v_max, cmd_omega_max) when on.

example:
  twmr path --config experiments/custom_robot.toml --scenario 0 --out path.png
"""

from __future__ import annotations

from pathlib import Path

from ..errors import UserError

# the units of the reference limits (twmr_core.splines.LIMIT_KEYS), for the printed summary
_UNITS = {"v_max": "m/s", "a_max": "m/s^2", "omega_max": "rad/s", "a_lat": "m/s^2"}


def add_arguments(p):
    p.add_argument("--config", required=True, metavar="X.toml", help="the experiment file")
    p.add_argument("--scenario", default="0", metavar="N",
                   help="the scenario: its index in [[scenarios]] (0 = the first) or its name; "
                        "'v0', 'v1', ... for the [[validation]] ones (default: 0)")
    p.add_argument("--out", default=None, metavar="FIG.png",
                   help="write the figure here (.png, .pdf or .svg)")


def _pick(exp, which: str):
    scen, val = list(exp.scenarios), list(exp.validation)
    if which.isdigit():
        i = int(which)
        if i < len(scen):
            return scen[i]
    elif which[:1] == "v" and which[1:].isdigit() and int(which[1:]) < len(val):
        return val[int(which[1:])]
    for s in scen + val:
        if s.name == which:
            return s
    names = ", ".join(f"{i} ({s.name})" for i, s in enumerate(scen))
    extra = "" if not val else f"; validation v0 .. v{len(val) - 1}"
    raise UserError(f"--scenario {which}: no such scenario in {exp.source}; it has {names}"
                    f"{extra}")


def _limits(spec, options) -> dict:
    lim = {} if spec.reference is None else dict(spec.reference.limits)
    for key, cmd in (("v_max", options.cmd_v_max), ("omega_max", options.cmd_omega_max)):
        if cmd > 0:
            lim.setdefault(key, float(cmd))
    return lim


def _check_out(out: str) -> None:
    suffix = Path(out).suffix.lower()
    if suffix not in (".png", ".pdf", ".svg"):
        raise UserError(f"--out {out}: give a figure name ending in .png, .pdf or .svg")
    parent = Path(out).parent
    if not parent.is_dir():
        raise UserError(f"--out {out}: no folder {parent}")


def _figure(spec, ref, t, lim: dict, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from twmr_core.references import R_TH, R_V, R_W, R_X, R_Y

    fig = plt.figure(figsize=(11, 5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.1, 1))
    ax = fig.add_subplot(grid[:, 0])
    ax.plot(ref[:, R_X], ref[:, R_Y], lw=1.5, label="reference")
    step = max(len(t) // 12, 1)
    ax.quiver(ref[::step, R_X], ref[::step, R_Y], np.cos(ref[::step, R_TH]),
              np.sin(ref[::step, R_TH]), angles="xy", width=0.004, color="C0", alpha=0.6)
    q0 = spec.q0
    ax.plot(ref[0, R_X], ref[0, R_Y], "o", color="C0", label="reference at t = 0")
    ax.quiver([q0[0]], [q0[1]], [np.cos(q0[2])], [np.sin(q0[2])], angles="xy", color="C3",
              width=0.008, label="robot start pose q0")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(spec.name)
    ax.legend(loc="best", fontsize=8)
    for row, (col, key, label) in enumerate(((R_V, "v_max", "v_r [m/s]"),
                                             (R_W, "omega_max", "ω_r [rad/s]"))):
        a = fig.add_subplot(grid[row, 1])
        a.plot(t, ref[:, col], lw=1.2)
        if key in lim:
            a.axhline(lim[key], color="grey", ls="--", lw=1, label=f"{key} = {lim[key]:g}")
            if col == R_W:
                a.axhline(-lim[key], color="grey", ls="--", lw=1)
            a.legend(loc="best", fontsize=8)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        if row == 1:
            a.set_xlabel("t [s]")
    fig.savefig(out, dpi=120)
    plt.close(fig)


def run(args) -> int:
    if args.out:
        _check_out(args.out)
    import numpy as np

    from twmr_core.references import R_V, R_W, R_X, R_Y

    from ..config import load_experiment

    exp = load_experiment(args.config)
    spec = _pick(exp, args.scenario)
    sc = spec.build(plant=exp.plant)
    t = np.arange(sc.n + 1) * sc.dt
    try:
        ref = sc.reference()
    except ValueError as exc:  # a built-in with a stop on the grid
        raise UserError(f"{exp.source}: scenario {spec.name!r}: {exc}") from None
    lim = _limits(spec, exp.options)
    length = float(np.sum(np.hypot(np.diff(ref[:, R_X]), np.diff(ref[:, R_Y]))))
    print(f"{spec.name}: trajectory {spec.trajectory}, length {length:.4g} m, duration "
          f"{t[-1]:.4g} s, peak speed {np.max(np.abs(ref[:, R_V])):.4g} m/s, peak turn rate "
          f"{np.max(np.abs(ref[:, R_W])):.4g} rad/s")
    if lim:
        print("limits: " + ", ".join(f"{k} = {v:.4g} {_UNITS.get(k, '')}".rstrip()
                                     for k, v in lim.items()))
    if args.out:
        _figure(spec, ref, t, lim, args.out)
        print(f"figure: {args.out}")
    return 0
