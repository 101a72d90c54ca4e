"""Figures of the report (matplotlib, no pyplot: each figure is a ``matplotlib.figure.Figure``
rendered by the Agg canvas, so that importing these modules never changes a user's backend).
One function per figure; each takes plain DataFrames or arrays and writes one PNG. No
simulation and no file reading happens here.

- :mod:`.runs`: time series of single runs (paths, errors, velocities and torques, β̂) and the
  membership functions;
- :mod:`.fitness`: the GA's fitness (convergence, best fitness over seeds);
- :mod:`.robustness`: the Monte Carlo robustness study;
- :mod:`.thesis`: the thesis's reported numbers against the ones reproduced here.
"""
