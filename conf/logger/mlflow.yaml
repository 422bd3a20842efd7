# Also track the run in MLflow (pip install 'hppo[mlflow]'): the resolved config as params,
# train/* and eval/* (and evaluate's / compare's headline figures) as metrics, the run
# folder's files as artifacts. The run folder is written first, as with tensorboard.
defaults:
  - schema_mlflow
  - _self_
tracking_uri: null  # null: the local file store outputs/mlruns (under the working directory)
experiment_name: null  # null: hppo-<command> (hppo-train, hppo-evaluate, hppo-compare)
run_name: null  # null: the run folder's name (a sweep job: <sweep folder>/<job number>)
