"""hppo.rl."""
