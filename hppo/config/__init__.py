"""Configuration: the schemas Hydra checks, composition, config → objects, resume.

The only layer that reads a config (a ``DictConfig``) and turns it into the
library's typed objects; the layers below take objects, the commands above
take what this layer builds.
"""
