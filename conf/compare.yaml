# hppo compare [plant=cartpole|acrobot] [seeds=N] [experiment=paper_full]
# The quick default (experiment=default) trains small budgets; paper_full is the full run.
# The per-plant training protocols (compare.cartpole, compare.acrobot) are the schema's
# defaults: hppo/config/commands.py, CompareProtocols.
defaults:
  - base
  - schema_compare
  - _self_  # before the experiment, so an experiment (paper_full) overrides this file
  - plant: null
  - experiment: default
  - logger: tensorboard  # logger=mlflow: also track the run in MLflow
hydra:
  job:
    name: compare
seeds: ${experiment.seeds}
episodes: ${experiment.episodes}
