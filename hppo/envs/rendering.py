"""RGB frames of a plant state (Pillow; imported lazily so the envs need no display)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hppo.types import FloatArray

WIDTH, HEIGHT = 600, 400


def render_frame(plant: Any, x: FloatArray, u: float = 0.0, t: float = 0.0) -> np.ndarray:
    """Draw one state as an ``(HEIGHT, WIDTH, 3)`` uint8 image."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (WIDTH, HEIGHT), (255, 255, 255))
    d = ImageDraw.Draw(img)
    p = plant.params
    if plant.name == "cartpole":
        span = 2.0 * plant.track_limit + 2.0 * float(np.max(p.pole_length)) * 2
        scale = WIDTH / span
        cx = WIDTH / 2 + x[0] * scale
        cy = HEIGHT * 0.6
        rail = plant.track_limit * scale
        d.line([(WIDTH / 2 - rail, cy + 15), (WIDTH / 2 + rail, cy + 15)], fill=(0, 0, 0), width=2)
        d.rectangle([cx - 30, cy - 15, cx + 30, cy + 15], fill=(80, 80, 80))
        length = 2.0 * float(np.max(p.pole_length)) * scale
        tip = (cx + length * np.sin(x[2]), cy + length * np.cos(x[2]))
        d.line([(cx, cy), tip], fill=(200, 120, 60), width=8)
        d.ellipse([cx - 5, cy - 5, cx + 5, cy + 5], fill=(60, 60, 200))
    else:
        l1, l2 = float(np.max(p.link_length_1)), float(np.max(p.link_length_2))
        scale = 0.45 * HEIGHT / (l1 + l2)
        ox, oy = WIDTH / 2, HEIGHT / 2
        e = (ox + l1 * scale * np.sin(x[0]), oy + l1 * scale * np.cos(x[0]))
        tip = (e[0] + l2 * scale * np.sin(x[0] + x[1]), e[1] + l2 * scale * np.cos(x[0] + x[1]))
        d.line([(ox, oy), e], fill=(0, 80, 200), width=8)
        d.line([e, tip], fill=(0, 160, 120), width=8)
        for c in ((ox, oy), e):
            d.ellipse([c[0] - 6, c[1] - 6, c[0] + 6, c[1] + 6], fill=(200, 200, 0))
    d.text((10, 10), f"t = {t:5.2f} s   {plant.input_name} = {u:+6.2f} {plant.input_unit}",
           fill=(0, 0, 0))  # fmt: skip
    return np.asarray(img, dtype=np.uint8)
