"""Matplotlib figures of single episodes and of Monte Carlo reward distributions.

Inputs are trajectory tables (:mod:`fipwc_cli.sim.episode`) or results tables
(:mod:`fipwc_cli.results.schema`) read from Parquet. Angles are plotted in
degrees, positions in metres, forces in newtons.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from fipwc_cli.model.params import PlantParams
from fipwc_cli.render import geometry

PAPER_SIZE = (6.4, 3.6)  # inches: readable at a journal column's width


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=150, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def angles(traj: pd.DataFrame, title: str, path: Path) -> Path:
    """Pendulum midpoint (φ) and tip (θ) angles over time, in degrees (the paper's Figs 5, 8)."""
    fig, ax = plt.subplots(figsize=PAPER_SIZE)
    ax.plot(traj["t"], np.degrees(traj["phi"]), label="midpoint φ")
    ax.plot(traj["t"], np.degrees(traj["theta"]), label="tip θ")
    ax.set(xlabel="time [s]", ylabel="angle [deg]", title=title)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def force(traj: pd.DataFrame, title: str, path: Path, F_max: float | None = None) -> Path:
    """Applied cart force over time [N] (the paper's Figs 6, 9)."""
    fig, ax = plt.subplots(figsize=PAPER_SIZE)
    ax.plot(traj["t"], traj["force"], color="tab:red", lw=0.8)
    if F_max is not None:
        for s in (-1, 1):
            ax.axhline(s * F_max, color="gray", ls="--", lw=0.8)
    ax.set(xlabel="time [s]", ylabel="force F [N]", title=title)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def motion(traj: pd.DataFrame, plant: PlantParams, title: str, path: Path, snapshots: int = 12) -> Path:
    """2D motion of cart, beam midpoint and tip: paths plus pendulum snapshots (Figs 7, 10, 11)."""
    x = traj[["z", "zdot", "phi", "phidot", "theta", "thetadot"]].to_numpy()
    g = geometry(x, plant)
    fig, ax = plt.subplots(figsize=PAPER_SIZE)
    ax.plot(g["cart"][:, 0], g["cart"][:, 1], color="tab:blue", lw=0.8, label="cart")
    ax.plot(g["mid"][:, 0], g["mid"][:, 1], color="tab:orange", lw=0.8, label="midpoint")
    ax.plot(g["tip"][:, 0], g["tip"][:, 1], color="tab:red", lw=0.8, label="tip")
    idx = np.linspace(0, len(x) - 1, snapshots).astype(int)
    for k, i in enumerate(idx):
        a = 0.25 + 0.75 * k / max(1, len(idx) - 1)
        pts = np.array([g["cart"][i], g["mid"][i], g["tip"][i]])
        ax.plot(pts[:, 0], pts[:, 1], "-o", color="k", alpha=a, lw=1, ms=2)
    ax.set(xlabel="horizontal position [m]", ylabel="height [m]", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def disturbances(traj: pd.DataFrame, title: str, path: Path) -> Path:
    """OU disturbance histories: cart (m/s) and pendulum rates (deg/s) (the paper's Figs 3-4)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(PAPER_SIZE[0], PAPER_SIZE[1] * 1.5), sharex=True)
    a1.plot(traj["t"], traj["d_zdot"], color="tab:blue")
    a1.set(ylabel="d_ż [m/s]", title=title)
    a2.plot(traj["t"], np.degrees(traj["d_phidot"]), label="d_φ̇")
    a2.plot(traj["t"], np.degrees(traj["d_thetadot"]), label="d_θ̇")
    a2.set(xlabel="time [s]", ylabel="rate disturbance [deg/s]")
    a2.legend()
    for a in (a1, a2):
        a.grid(alpha=0.3)
    return _save(fig, path)


def gif(traj: pd.DataFrame, plant: PlantParams, path: Path, stride: int = 5, dt: float = 0.01) -> Path:
    """Animated GIF of the episode (every ``stride``-th step), drawn by :func:`fipwc_cli.render.draw_frame`."""
    from PIL import Image

    from fipwc_cli.render import draw_frame

    x = traj[["z", "zdot", "phi", "phidot", "theta", "thetadot"]].to_numpy()
    frames = [Image.fromarray(draw_frame(x[i], plant)) for i in range(0, len(x), max(1, stride))]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.gif")
    frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=int(1000 * dt * stride), loop=0)
    tmp.replace(path)
    return path
