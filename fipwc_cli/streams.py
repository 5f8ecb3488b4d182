"""Seeds of the random streams that must never meet (a module of constants: importing it costs nothing).

Run i of a study with seed s draws from the stream (s, i) (:func:`fipwc_cli.disturbances.draw_runs`). Studies are
scored on seed 0, tuned on seeds such as 1000, validated in training on seed 10000, and training episodes draw from
``TRAIN_STREAM_BASE + seed``, so no tuning or training ever sees a run it is scored on.
"""

TRAIN_STREAM_BASE = 1_000_000
"""Training episodes use stream seed ``TRAIN_STREAM_BASE + seed``: disjoint from ``fipwc mc``'s seed 0,
the tuning seed 1000 and the validation seed 10000."""
