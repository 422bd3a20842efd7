"""The ``hppo`` command line: its entry point, ``--help`` pages, first checks and ``report``."""
