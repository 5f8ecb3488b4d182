"""Packaging detail that pyproject.toml cannot express: the repository's top-level ``conf/`` (Hydra
configs) ships inside the wheel as the package ``fipwc_cli.conf``, so an installed ``fipwc`` finds its
configs from any folder (``fipwc_cli/paths.py``). Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["fipwc_cli", "fipwc_cli.*"]), "fipwc_cli.conf"],
    package_dir={"fipwc_cli.conf": "conf"},
    package_data={"fipwc_cli": ["py.typed", "policies/**/*"], "fipwc_cli.conf": ["*.yaml", "**/*.yaml"]},
)
