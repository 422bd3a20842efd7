"""``hppo compare``: the paper's tables, and the figures and rows around them.

Trained models cached per config, the cells evaluated per (plant, controller), the noise
figure, the robustness rows and the outputs.
"""
