"""hppo.controllers."""
