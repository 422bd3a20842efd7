"""One module (or package) per ``hppo`` command.

The commands: train, evaluate, compare, robustness, export, linearize.  Each reads its
composed config, builds through :mod:`hppo.config`, runs through :mod:`hppo.evaluation` or
:mod:`hppo.rl` and writes its run folder through :mod:`hppo.runs`.
"""
