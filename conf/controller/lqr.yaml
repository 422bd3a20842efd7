# LQR on the linearisation at upright; Q (diagonal) and R null = per-plant defaults.
defaults:
  - schema_lqr
  - _self_
