# @package _global_
# A hybrid for RealAIGym's performance board (simulation v2), for `hppo train`:
#   hppo train plant=acrobot plant.preset=realaigym experiment=realaigym_performance
#   hppo robustness controller=hybrid model=<run> estimator=kalman estimator.delay=0.01
# PPO acts every 5 control periods (0.01 s) instead of 0.1 s, and the swing-up reward
# charges the torque and (five times more than eq. 15) the rates, so the swing-up lifts the
# links with less work, torque and speed. The weights, the period and the checkpoint were
# chosen on the validation split's performance runs (`protocol.split=validation`); the
# candidates and their scores are in benchmarks/README.md. It trades some robustness for it.
experiment:
  name: realaigym_performance
action_repeat: 5
total_steps: 1000000
task:
  acrobot_effort_weight: 3.0
  acrobot_weights: [1.0, 0.05, 0.005, 0.005]
