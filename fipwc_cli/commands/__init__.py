"""The command layer: one module per ``fipwc`` command, each composing the services below it.

The flow is one way: ``cli`` (options → overrides) → ``validate`` and ``tasks`` (checks, the Hydra task) →
``commands`` → services (``montecarlo``, ``train``, ``report``, ``results``) → ``sim``, ``controllers``, ``model``.
Nothing below this package imports it, ``cli``, ``tasks`` or ``validate`` (``tests/test_layers.py``).

Every command run under Hydra is in :data:`fipwc_cli.commands.dispatch.COMMANDS` (name → its module, whose
``check(cfg)`` refuses bad input in one line and whose ``run(cfg, out)`` runs it). This ``__init__`` imports
nothing, so a command module that imports a sibling never re-enters its own package.
"""

