# Kalman filter (python-control dlqe on the discretised upright linearisation, the
# nonlinear model as predictor); measured: positions (angles, cart) | all.
defaults:
  - schema_kalman
  - _self_
