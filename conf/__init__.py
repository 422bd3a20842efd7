"""The Hydra config files of the ``hppo`` commands, installed as the package ``hppo.conf``."""
