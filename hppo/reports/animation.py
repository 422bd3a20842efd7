"""Animations: frames (RGB arrays) into a looping GIF."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def write_gif(frames: Sequence[np.ndarray], path: Path, *, fps: float = 25.0,
              size: tuple[int, int] | None = (300, 200)) -> Path | None:  # fmt: skip
    """Write ``frames`` (H, W, 3 uint8 each) as a looping GIF; None if there are none."""
    from PIL import Image

    if not len(frames):
        return None
    images = [Image.fromarray(np.asarray(f)) for f in frames]
    if size is not None:
        images = [im.resize(size) for im in images]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps),
                   loop=0)  # fmt: skip
    return Path(path)
