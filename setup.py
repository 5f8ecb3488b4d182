"""Packaging detail that pyproject.toml cannot express: the repository's top-level ``conf/`` (Hydra
configs) ships inside the wheel as the package ``fipwc_cli.conf``, so an installed ``fipwc`` finds its
configs from any folder (``fipwc_cli/paths.py``), and the shipped policies' files that loading them needs; and
``fipwc-gymnasium.pth``, at the top of site-packages, which makes ``gymnasium.make("fipwc/FIPWC-v0")`` work with
no prior import (``_fipwc_gymnasium.py`` says how). Everything else is in pyproject.toml."""

from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py
from setuptools.command.editable_wheel import editable_wheel

# One line, run by `site` at every interpreter start: it imports the stdlib-only hook module and installs it; if the
# module is gone (a half-removed install) it does nothing, instead of printing a traceback at every start.
PTH_NAME = "fipwc-gymnasium.pth"
PTH_LINE = ('import sys; exec("try:\\n import _fipwc_gymnasium\\nexcept ImportError:\\n pass\\n'
            'else:\\n _fipwc_gymnasium.install()")\n')


class build_py_with_pth(build_py):
    """Writes the ``.pth`` file at the top of the build folder, so the wheel holds it beside ``fipwc_cli/`` (as
    pytest-cov's and pytest-socket's setup.py ship theirs)."""

    def run(self):
        super().run()
        Path(self.build_lib).mkdir(parents=True, exist_ok=True)
        Path(self.build_lib, PTH_NAME).write_text(PTH_LINE, encoding="utf-8")

    def get_outputs(self, include_bytecode=True):
        return [*super().get_outputs(include_bytecode), str(Path(self.build_lib, PTH_NAME))]


class _StrategyWithPth:
    """An editable install's strategy (setuptools' meta path finder) plus the ``.pth`` file at the wheel's top. Its
    name sorts after ``__editable__.fipwc-*.pth``, so the finder that maps ``_fipwc_gymnasium`` to this checkout is
    installed first."""

    def __init__(self, strategy):
        self.strategy = strategy

    def __enter__(self):
        self.strategy.__enter__()
        return self

    def __exit__(self, *exc):
        return self.strategy.__exit__(*exc)

    def __call__(self, wheel, files, mapping):
        self.strategy(wheel, files, mapping)
        wheel.writestr(PTH_NAME, PTH_LINE.encode("utf-8"))


class editable_wheel_with_pth(editable_wheel):
    """``pip install -e .``: setuptools' editable wheel holds only what its strategy writes (build_py's folder is
    thrown away), so the ``.pth`` file is added there. ``_select_strategy`` is setuptools-internal: without it the
    editable install still works, only the plain env id then needs ``import fipwc_cli``."""

    def _select_strategy(self, *args, **kwargs):
        return _StrategyWithPth(super()._select_strategy(*args, **kwargs))


setup(
    packages=[*find_packages(include=["fipwc_cli", "fipwc_cli.*"]), "fipwc_cli.conf"],
    py_modules=["_fipwc_gymnasium"],
    package_dir={"fipwc_cli.conf": "conf"},
    # A shipped policy is what `shipped:NAME` loads: its model file, with its README, resolved training config and
    # train_info.json as metadata. Learning curves, evaluation CSVs and training logs stay in the repository.
    package_data={"fipwc_cli": ["py.typed", "hyperparams/*.yml", "policies/*/model.zip", "policies/*/README.md",
                                "policies/*/config.yaml", "policies/*/train_info.json",
                                "policies/ce_student/student.npz"],
                  "fipwc_cli.conf": ["*.yaml", "**/*.yaml"]},
    cmdclass={"build_py": build_py_with_pth,
              **({"editable_wheel": editable_wheel_with_pth} if hasattr(editable_wheel, "_select_strategy") else {})},
)
