"""hppo.experiments."""
