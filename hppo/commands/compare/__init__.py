"""``hppo compare``: the paper's tables, trained models cached per config, the cells
evaluated per (plant, controller), the noise figure, the robustness rows and the outputs.
"""
