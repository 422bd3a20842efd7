defaults:
  - schema_torque_noise
  - _self_
