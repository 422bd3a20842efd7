# SLURM through submitit (extra `cluster`): one array job per sweep, one task per job.
#   hppo train -m hydra/launcher=slurm hydra.launcher.partition=gpu seed=0,1,2,3,4
# Every field of hydra/launcher=submitit_slurm can be overridden the same way
# (`hppo train --cfg hydra -p hydra.launcher` lists them).  hydra/launcher=submitit_local
# runs the same code path on this machine.
defaults:
  - submitit_slurm

timeout_min: 240  # per job [min]
cpus_per_task: 2  # PPO steps the batched env in one process; torch uses 1 thread
tasks_per_node: 1
mem_gb: 8
nodes: 1
array_parallelism: 64  # jobs of the sweep running at once
partition: null
setup: []  # shell lines run before each job, e.g. ["source .venv/bin/activate"]
