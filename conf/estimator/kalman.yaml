# Kalman filter (python-control dlqe on the discretised upright linearisation, the
# nonlinear model as predictor); measured: positions (angles, cart) | all; delay: the
# measurement delay [s] it predicts through (0: none); delays: instead, a bank of filters,
# one per assumed delay, telling the one whose recent innovations are smallest;
# disturbance_std > 0: also estimate the joints' generalised forces (a disturbance
# observer; 0: none).
defaults:
  - schema_kalman
  - _self_
