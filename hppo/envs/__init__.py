"""hppo.envs."""
