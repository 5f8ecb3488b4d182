"""``fipwc train``: train an agent (SB3 or ES) into its run folder (the service is :mod:`fipwc_cli.train.run`)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from fipwc_cli.paths import check_writable


def check(cfg: DictConfig) -> None:
    from fipwc_cli.train.checks import check_train_config
    from fipwc_cli.train.run import check_run_folder

    check_writable(str(cfg.train.out_dir), "train.out_dir")
    check_train_config(cfg)
    check_run_folder(cfg)


def run(cfg: DictConfig, out: Path | None) -> Path:
    from fipwc_cli.train.run import train

    return train(cfg, out)
