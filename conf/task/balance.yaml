# Task 'balance' (see hppo/envs/tasks.py for rewards, start states and episode end).
defaults:
  - schema_task
  - _self_
name: balance
