"""GIF frames (fipwc_cli/frame.py) and the falls-over caption of episode figures."""

import numpy as np
import pandas as pd

from fipwc_cli.frame import draw_frame
from fipwc_cli.model.params import PlantParams

TIP = (170, 30, 30)


def _tip_pixels(img: np.ndarray) -> int:
    return int(np.all(img == TIP, axis=-1).sum())


def test_the_whole_tip_is_drawn_upright_hanging_and_sideways():
    p = PlantParams()
    up = _tip_pixels(draw_frame(np.zeros(6), p, caption="t = 0.00 s"))
    assert up > 200  # a 9 px disc
    for phi, th in ((np.pi, np.pi), (np.pi / 2, np.pi / 2), (-np.pi / 2, -np.pi / 2), (-2.5, 2.0)):
        img = draw_frame(np.array([0.3, 0, phi, 0, th, 0]), p, caption="t = 1.00 s")
        assert _tip_pixels(img) == up, (phi, th)  # never clipped by the frame's edge


def test_the_caption_is_drawn_above_the_pendulum():
    p = PlantParams()
    stamped = draw_frame(np.zeros(6), p, caption="t = 1.23 s")
    band = stamped[:26]
    assert (np.all(band < 100, axis=-1)).sum() > 20  # dark text pixels
    assert _tip_pixels(band) == 0 and _tip_pixels(stamped) > 200  # the upright tip stays below the caption


def test_fall_note_names_when_the_pendulum_falls_over():
    from fipwc_cli.report.figures import fall_note

    t = np.arange(5) * 0.5
    up = pd.DataFrame({"t": t, "phi": np.radians([0, 10, -20, 5, 0]), "theta": np.radians([0, 5, 30, 0, 1])})
    assert fall_note(up) is None
    over = up.assign(theta=np.radians([0, 5, 95, 180, 200]))
    assert fall_note(over) == "the pendulum falls over at t = 1.00 s (|φ| or |θ| beyond 90°, up to 200°)"


def test_learning_curve_title_names_the_runs_validation_setting(tmp_path):
    """The validation panel's title comes from the run's own config, not a hard-coded 200 runs of seed 10000."""
    from fipwc_cli.report.figures import _validation_title

    (tmp_path / "config.yaml").write_text("train:\n  eval_runs: 64\n  eval_seed: 12345\n")
    assert _validation_title(tmp_path) == "validation: 64 runs of seed 12345 per scenario"
    assert _validation_title(tmp_path / "missing") == "validation runs"


def _run_folder(tmp_path, means, baselines):
    import json

    tmp_path.mkdir()
    pd.DataFrame({"timesteps": np.arange(1, len(means) + 1) * 5, "mean": means, "median": means}).to_csv(
        tmp_path / "evaluations.csv", index=False)
    (tmp_path / "eval_baselines.json").write_text(json.dumps(
        {k: {"mean": v, "median": v} for k, v in baselines.items()}))
    return tmp_path


def test_learning_curve_zooms_on_a_residual_that_stays_near_its_base_law(tmp_path, monkeypatch):
    """A residual within a few per run of its base law would be a flat line beside the zero-force and PD lines: the
    validation panel gains an inset of the policy against its base; a policy far from its baselines, or one with no
    base law, gets none."""
    import matplotlib.pyplot as plt

    from fipwc_cli.report import figures

    shown = []  # per figure: the inset axes of its validation panel
    monkeypatch.setattr(figures, "_save", lambda fig, path: shown.append(len(fig.axes[0].child_axes)) or plt.close(fig))
    near = _run_folder(tmp_path / "near", [-238.5, -237.1, -238.0],
                       {"zero": -1488.0, "pd": -1109.0, "drift_law": -237.6})
    far = _run_folder(tmp_path / "far", [-640.0, -250.0, -220.0], {"zero": -790.0, "pd": -610.0, "nonlinear": -262.0})
    no_base = _run_folder(tmp_path / "no_base", [-611.0, -609.0], {"zero": -790.0, "pd": -610.0})
    for d in (near, far, no_base):
        figures.learning_curve(d, d / "lc.png", x_label="ES generations")
    assert shown == [1, 0, 0]
