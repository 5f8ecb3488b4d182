"""fipwc: robust control versus reinforcement learning on a flexible inverted pendulum on a cart.

Importing the package registers the Gymnasium environment ``fipwc/FIPWC-v0`` (and its vector env, for
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) unless it is registered already: an installed
fipwc registers it whenever Gymnasium is imported, with no import of this package (``_fipwc_gymnasium``, run by the
``fipwc-gymnasium.pth`` file the wheel puts in site-packages), with the same spec (tests/test_interop.py).
Heavy dependencies (torch, stable-baselines3) are imported lazily by the modules that need them.

The Python API (:mod:`fipwc_cli.api`): :func:`run_study`, :func:`simulate`, :func:`compare`,
:func:`load_controller`, :func:`make_env` and the :class:`Study` they return.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"
ENV_ID = "fipwc/FIPWC-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="fipwc_cli.env:FIPWCEnv", vector_entry_point="fipwc_cli.vector_env:FIPWCVectorEnv",
             max_episode_steps=None)

from fipwc_cli.api import Study, compare, load_controller, make_env, run_study, simulate  # noqa: E402

__all__ = ["ENV_ID", "Study", "compare", "load_controller", "make_env", "run_study", "simulate"]
