"""Registers ``fipwc/FIPWC-v0`` with Gymnasium whenever Gymnasium is imported, so that a fresh interpreter's
``gymnasium.make("fipwc/FIPWC-v0")`` works with no ``import fipwc_cli`` first.

Gymnasium 0.26-0.29 did this through ``gymnasium.envs`` entry points: ``load_env_plugins()``, called at the end of
``gymnasium/envs/__init__.py`` (Farama-Foundation/Gymnasium#125). Gymnasium 1.x has no plugin system (its removal
for 1.0 was discussed in Farama-Foundation/Arcade-Learning-Environment#487; the 1.4 registration.py reads no entry
points) and no other hook: only ``make("module:id")`` imports a module. So the wheel ships ``fipwc-gymnasium.pth``
at the top of site-packages (written by setup.py, as pytest-cov's and pytest-socket's setup.py ship theirs), whose
one line runs :func:`install` at interpreter start, and swallows an ImportError if this module is gone.

:func:`install` costs one list insert: a meta path finder that answers no import itself (it returns None for every
name but ``gymnasium.envs``, a post-import hook as in ``wrapt.importer``). For ``gymnasium.envs`` it takes the spec
the other finders give, and once that package's ``__init__`` has run (where Gymnasium used to load its plugins) it
registers the id with *string* entry points and removes itself. Nothing of fipwc (pandas, numba, torch) is imported
until ``gymnasium.make`` loads ``fipwc_cli.env``; a program that imports Gymnasium for other envs gets one more
registry entry and nothing else, and a registration that fails there is a RuntimeWarning, never an error of
that program's ``import gymnasium``. ``fipwc_cli/__init__.py`` registers the same spec only if the id is not
registered yet, so the two never register twice (tests/test_interop.py checks the specs are the same).

Standard library only, and nothing at start that ``site`` has not imported already (not even ``__future__``, a
fifth of a millisecond): it must not import fipwc_cli or Gymnasium itself.
"""

import sys

ENV_ID = "fipwc/FIPWC-v0"
SPEC = {"entry_point": "fipwc_cli.env:FIPWCEnv", "vector_entry_point": "fipwc_cli.vector_env:FIPWCVectorEnv",
        "max_episode_steps": None}
_TARGET = "gymnasium.envs"


def register() -> None:
    """Register :data:`ENV_ID` in Gymnasium's registry, unless it is there or ``fipwc_cli`` is not installed."""
    from importlib.util import find_spec

    from gymnasium.envs.registration import register as gym_register
    from gymnasium.envs.registration import registry

    if ENV_ID not in registry and find_spec("fipwc_cli") is not None:
        gym_register(id=ENV_ID, **SPEC)


def _register_quietly() -> None:
    # Runs inside another program's `import gymnasium`: nothing may break that import.
    try:
        register()
    except Exception as e:
        import warnings

        warnings.warn(f"fipwc could not register {ENV_ID} with Gymnasium ({e!r}); "
                      f"gymnasium.make('fipwc_cli:{ENV_ID}') imports fipwc_cli and registers it", RuntimeWarning,
                      stacklevel=2)


class _Finder:
    """Meta path finder: finds nothing itself; for ``gymnasium.envs`` it hooks the found loader (module docstring)."""

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname != _TARGET:
            return None
        uninstall()
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            spec = find(fullname, path, target) if find is not None else None
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        exec_module = getattr(loader, "exec_module", None)
        if exec_module is None:
            return spec

        def exec_then_register(module):
            exec_module(module)  # a shared loader (zipimport) may load other modules meanwhile: only ours registers
            if getattr(module, "__name__", None) == _TARGET:
                vars(loader).pop("exec_module", None)
                _register_quietly()

        try:
            loader.exec_module = exec_then_register
        except (AttributeError, TypeError):  # a loader that takes no attributes: leave the import alone
            pass
        return spec


def install() -> None:
    """Hook Gymnasium's import (the ``.pth`` file calls this at interpreter start); register now if it is imported."""
    if _TARGET in sys.modules:
        _register_quietly()
    elif _Finder not in sys.meta_path:
        sys.meta_path.insert(0, _Finder)


def uninstall() -> None:
    """Remove the hook (it removes itself once Gymnasium is imported)."""
    while _Finder in sys.meta_path:
        sys.meta_path.remove(_Finder)
