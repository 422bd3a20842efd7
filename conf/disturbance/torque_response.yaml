defaults:
  - schema_torque_response
  - _self_
