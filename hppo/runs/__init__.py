"""Run folders and what each run needs around its results.

The command line beside every result, never-overwrite checks, tracking, resource
estimates, the sweep objective and signal handling.
"""
