"""The stream seeds that must never meet (fipwc_cli/streams.py), and tune's check of them without SB3 or torch."""

from __future__ import annotations

import subprocess
import sys

import pytest

from fipwc_cli.errors import ConfigError
from fipwc_cli.streams import TRAIN_STREAM_BASE
from fipwc_cli.train.vecenv import TRAIN_STREAM_BASE as VECENV_BASE
from fipwc_cli.validate import compose
from tests.conftest import REPO


def test_training_uses_the_one_stream_base():
    assert VECENV_BASE == TRAIN_STREAM_BASE == 1_000_000


@pytest.mark.parametrize("seed", [TRAIN_STREAM_BASE, TRAIN_STREAM_BASE + 7])
def test_a_tuning_seed_in_the_training_streams_is_refused_in_one_line(seed):
    from fipwc_cli.tune.check import _check_seed

    with pytest.raises(ConfigError, match=rf"tune.seed={seed} may be a training stream \(seeds >= 1,000,000\)"):
        _check_seed(compose(["+tune=pd", f"tune.seed={seed}"]))


def test_the_seed_check_imports_neither_sb3_nor_torch():
    code = ("import sys; from fipwc_cli.validate import compose; from fipwc_cli.tune.check import _check_seed; "
            "_check_seed(compose(['+tune=pd'])); print(sorted(m for m in ('torch', 'stable_baselines3') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
