"""Packaging detail that pyproject.toml cannot express: the repository's top-level ``conf/`` (Hydra
configs) ships inside the wheel as the package ``fipwc_cli.conf``, so an installed ``fipwc`` finds its
configs from any folder (``fipwc_cli/paths.py``), and the shipped policies' files that loading them needs. Everything
else is in pyproject.toml."""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["fipwc_cli", "fipwc_cli.*"]), "fipwc_cli.conf"],
    package_dir={"fipwc_cli.conf": "conf"},
    # A shipped policy is what `shipped:NAME` loads: its model file, with its README, resolved training config and
    # train_info.json as metadata. Learning curves, evaluation CSVs and training logs stay in the repository.
    package_data={"fipwc_cli": ["py.typed", "hyperparams/*.yml", "policies/*/model.zip", "policies/*/README.md",
                                "policies/*/config.yaml", "policies/*/train_info.json"],
                  "fipwc_cli.conf": ["*.yaml", "**/*.yaml"]},
)
