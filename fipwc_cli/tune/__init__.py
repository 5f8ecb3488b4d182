"""``fipwc tune TARGET``: Optuna studies for controller gains and training hyper-parameters.

TARGET is ``pd`` or ``nonlinear`` (controller gains, scored directly with the batch MC engine) or
``es`` or ``ddpg`` (training hyper-parameters: each trial trains with ``fipwc train``'s loop, reports
validation evaluations and can be pruned). Search spaces and settings are ``conf/tune/<target>.yaml``.

Modules: :mod:`.space` (search spaces), :mod:`.storage` (storage URLs), :mod:`.objective` (one
objective per target), :mod:`.check` (up-front checks, before anything is written), :mod:`.study`
(create or continue a study, worker processes, Ctrl-C), :mod:`.results` (preset, top-5 table, plots).
"""

from __future__ import annotations

CONTROLLER_TARGETS = ("pd", "nonlinear")
"""Targets whose trials are controller configs, scored directly on the tuning runs."""
TRAINING_TARGETS = ("es", "ddpg")
"""Targets whose trials are training runs, with intermediate validation reports for pruning."""
TARGETS = CONTROLLER_TARGETS + TRAINING_TARGETS
