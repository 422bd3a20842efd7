"""hppo.reports."""
