"""``fipwc tune TARGET``: an Optuna search over a controller's gains or an agent's hyper-parameters (the service
is :mod:`fipwc_cli.tune.optuna_study`)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig


def check(cfg: DictConfig) -> None:
    from fipwc_cli.tune.check import check_tune_config

    check_tune_config(cfg)


def run(cfg: DictConfig, out: Path | None) -> Path:
    from fipwc_cli.tune.optuna_study import run_tune

    return run_tune(cfg, out)
