defaults:
  - schema_impulse
  - _self_
# a 5 N push on the cart (5 N m on the acrobot's shoulder) at t = 5 s for 0.1 s
magnitude: 5.0
start: 5.0
duration: 0.1
