"""hppo.disturbances."""
