"""hppo.reports."""

#: episodes of the rolling mean applied to each run's learning curve (defined here, not in
#: :mod:`hppo.reports.curves`, so ``hppo report --help`` shows it without matplotlib)
CURVE_WINDOW = 20
