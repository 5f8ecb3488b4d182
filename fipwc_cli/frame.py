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


def draw_frame(x: np.ndarray, p: PlantParams, size: tuple[int, int] = (600, 400), caption: str | None = None
               ) -> np.ndarray:
    """An RGB image (H, W, 3) uint8 of the system at state x, with an optional ``caption`` (e.g. the time).

    The pivot sits mid-height and the scale fits the whole pendulum (length l + L) in every direction,
    so a pendulum that has swung over or hangs below the cart is drawn whole, tip included.
    """
    from PIL import Image, ImageDraw

    w, h = size
    band = 28 if caption else 0  # px at the top kept for the caption, so an upright tip never covers it
    margin = 14  # px between the tip's largest reach and the drawing area's edge (the tip disc is 9 px)
    reach = p.l + p.L  # m, the farthest the tip can be from the pivot
    scale = (min(w, h - band) / 2 - margin) / reach
    y0 = band + (h - band) / 2  # the pivot's height in pixels: the middle of the drawing area
    g = geometry(np.asarray(x, dtype=float), p)
    cx0 = float(g["cart"][0])

    def px(pt):  # world (m) → pixels, camera follows the cart horizontally
        return (w / 2 + (pt[0] - cx0) * scale, y0 - pt[1] * scale)

    img = Image.new("RGB", size, (255, 255, 255))
    d = ImageDraw.Draw(img)
    c = px(g["cart"])
    d.line([(0, c[1]), (w, c[1])], fill=(170, 170, 170), width=2)  # the rail the cart runs on
    for k in range(-9, 10):  # ticks every 0.1 m, so the cart's motion shows although the camera follows it
        tx = w / 2 + (round(cx0, 1) + 0.1 * k - cx0) * scale
        d.line([(tx, c[1] + 2), (tx, c[1] + 8)], fill=(170, 170, 170), width=1)
    d.rectangle([c[0] - 40, c[1] - 12, c[0] + 40, c[1] + 12], fill=(40, 90, 160))
    m, t = px(g["mid"]), px(g["tip"])
    d.line([c, m], fill=(200, 120, 40), width=6)
    d.line([m, t], fill=(200, 120, 40), width=6)
    d.ellipse([m[0] - 5, m[1] - 5, m[0] + 5, m[1] + 5], fill=(90, 90, 90))
    d.ellipse([t[0] - 9, t[1] - 9, t[0] + 9, t[1] + 9], fill=(170, 30, 30))
    if caption:
        from PIL import ImageFont

        try:
            font = ImageFont.load_default(size=15)  # Pillow >= 10.1 scales its built-in font
        except TypeError:
            font = ImageFont.load_default()
        d.text((10, 6), caption, fill=(0, 0, 0), font=font)
    return np.asarray(img)
