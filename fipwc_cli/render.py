"""Frame drawing for the env's ``rgb_array`` mode and GIFs: cart, beam and tip (PIL, no screen)."""

from __future__ import annotations

import numpy as np

from fipwc_cli.model.params import PlantParams


def geometry(x: np.ndarray, p: PlantParams) -> dict[str, np.ndarray]:
    """Positions [m] of cart pivot, beam midpoint and tip for states x (..., 6).

    From the Lagrangian's kinematics: midpoint = (z + l sinφ, l cosφ);
    tip = midpoint + (L sinθ, L cosθ).
    """
    z, phi, th = x[..., 0], x[..., 2], x[..., 4]
    cart = np.stack([z, np.zeros_like(z)], -1)
    mid = np.stack([z + p.l * np.sin(phi), p.l * np.cos(phi)], -1)
    tip = mid + np.stack([p.L * np.sin(th), p.L * np.cos(th)], -1)
    return {"cart": cart, "mid": mid, "tip": tip}


def draw_frame(x: np.ndarray, p: PlantParams, size: tuple[int, int] = (600, 400),
               view: float = 1.2) -> np.ndarray:
    """An RGB image (H, W, 3) uint8 of the system at state x; ``view`` is the visible width [m]."""
    from PIL import Image, ImageDraw

    w, h = size
    scale = w / view
    g = geometry(np.asarray(x, dtype=float), p)
    cx0 = float(g["cart"][0])

    def px(pt):  # world (m) → pixels, camera follows the cart horizontally
        return (w / 2 + (pt[0] - cx0) * scale, h * 0.8 - pt[1] * scale)

    img = Image.new("RGB", size, (255, 255, 255))
    d = ImageDraw.Draw(img)
    d.line([(0, h * 0.8 + 12), (w, h * 0.8 + 12)], fill=(120, 120, 120), width=2)
    c = px(g["cart"])
    d.rectangle([c[0] - 40, c[1] - 12, c[0] + 40, c[1] + 12], fill=(40, 90, 160))
    m, t = px(g["mid"]), px(g["tip"])
    d.line([c, m], fill=(200, 120, 40), width=6)
    d.line([m, t], fill=(200, 120, 40), width=6)
    d.ellipse([m[0] - 5, m[1] - 5, m[0] + 5, m[1] + 5], fill=(90, 90, 90))
    d.ellipse([t[0] - 9, t[1] - 9, t[0] + 9, t[1] + 9], fill=(170, 30, 30))
    return np.asarray(img)
