"""hppo: hybrid PPO / sliding-mode control of underactuated systems."""

__version__ = "0.1.0"
