"""The command layer: one module per ``fipwc`` command, each composing the services below it.

The flow is one way: ``cli`` (options → overrides) → ``validate`` and ``tasks`` (checks, the Hydra task) →
``commands`` → services (``study``, ``train``, ``report``, ``results``) → ``sim``, ``controllers``, ``model``.
Nothing below this package imports it, ``cli``, ``tasks`` or ``validate`` (``tests/test_layers.py``).
"""
