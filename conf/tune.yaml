# hppo tune hparams_search=<preset> [hparams_search.n_trials=N] [key=value ... of the command]
# An Optuna study of the command the preset names (hppo/commands/tune.py); its settings
# are the schema's defaults (TuneConfig in hppo/config/commands.py), the search's the
# preset's (SearchConfig in hppo/config/search_schemas.py).
defaults:
  - base
  - schema_tune
  - hparams_search: smc_gains  # smc_gains | ppo_lr_width
  - _self_
hydra:
  job:
    name: tune
