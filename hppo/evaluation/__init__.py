"""Evaluation: the Monte-Carlo episodes, their metrics, convergence, the hand-over, protocols.

Takes built objects (plant, task, disturbance, estimator, controller), never a
config; the commands above decide what to run and where to write it.
"""
