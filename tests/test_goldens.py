"""The golden numbers (tests/golden/goldens.py): a change to physics, configs, streams or policies fails here."""

import json

import pytest

from tests.golden.goldens import CONTROLLERS, GAIN_PATH, PATH, SCENARIOS, compute_one, design_gain


def test_goldens_cover_every_controller_and_scenario():
    stored = json.loads(PATH.read_text())
    assert set(stored) == {f"{c}/{s}" for c in CONTROLLERS for s in SCENARIOS}


@pytest.mark.parametrize("key", [f"{c}/{s}" for c in CONTROLLERS for s in SCENARIOS])
def test_study_mean_equals_its_golden(key):
    """One study per case (so a parallel test run shares them out)."""
    stored = json.loads(PATH.read_text())[key]
    got = compute_one(*key.split("/"))
    if key.split("/")[0] in ("ddpg", "best"):
        # torch's float32 kernels may round differently on another CPU; any real change moves far more.
        assert got == pytest.approx(stored, rel=1e-6), "run `python -m tests.golden.goldens --update`"
    else:
        assert got == stored, "a deliberate change? run `python -m tests.golden.goldens --update`"


def test_lqr_design_equals_its_golden_gain():
    # The simulated LQR row uses this gain rounded (goldens.GAIN_DIGITS): the design itself is pinned here.
    assert design_gain() == pytest.approx(json.loads(GAIN_PATH.read_text()), rel=1e-9, abs=0)
