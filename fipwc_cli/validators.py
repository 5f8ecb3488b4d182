"""One home for the value checks of configs and options: each raises one line that names the key, the value
and an example of a good value (the project's bad-input rule), as the error class the caller's layer uses.

``where`` is the key's dotted prefix (``"controller"`` gives ``controller.horizon``).
"""

from __future__ import annotations

import math
from typing import Any

from fipwc_cli.errors import ControllerError


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float)


def number(v: Any, key: str, *, example: Any, positive: bool = False, nonneg: bool = False,
           allow_none: bool = False, where: str = "controller", error: type[Exception] = ControllerError
           ) -> float | None:
    """``v`` as a finite float (positive or non-negative when asked; ``None`` passes when ``allow_none``)."""
    name = f"{where}.{key}" if where else key
    if v is None and allow_none:
        return None
    if not _is_number(v) or not math.isfinite(v):
        raise error(f"{name} must be a finite number, got {v!r}; e.g. {name}={example}")
    if positive and not v > 0:
        raise error(f"{name} must be positive, got {v!r}; e.g. {name}={example}")
    if nonneg and v < 0:
        raise error(f"{name} must be non-negative, got {v!r}; e.g. {name}={example}")
    return float(v)


def integer(v: Any, key: str, *, example: Any, lo: int = 1, hi: int | None = None, unit: str = "",
            where: str = "controller", error: type[Exception] = ControllerError) -> int:
    """``v`` as an int in ``[lo, hi]`` (a bool is not an integer here); ``unit`` is said in the message."""
    name = f"{where}.{key}" if where else key
    span = f"≥ {lo}" if hi is None else f"in [{lo}, {hi}]"
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        raise error(f"{name} must be an integer {span}{f' ({unit})' if unit else ''}, got {v!r}; "
                    f"e.g. {name}={example}")
    return v


def flag(v: Any, key: str, *, example: Any = "true", where: str = "controller",
         error: type[Exception] = ControllerError) -> bool:
    """``v`` if it is a boolean (YAML's true/false; not 0/1 nor a string)."""
    name = f"{where}.{key}" if where else key
    if not isinstance(v, bool):
        raise error(f"{name} must be true or false, got {v!r}; e.g. {name}={example}")
    return v


def choice(v: Any, key: str, choices, *, where: str = "controller", error: type[Exception] = ControllerError):
    """``v`` if it is one of ``choices``."""
    name = f"{where}.{key}" if where else key
    if v not in choices:
        raise error(f"{name} must be one of {list(choices)}, got {v!r}")
    return v


def plant_input(v: Any, label: Any, choices, *, oracle_label: str, where: str = "controller") -> str:
    """A controller's ``plant`` input, one of ``choices``; YAML's unquoted ``true`` is the oracle (it knows each
    run's drawn plant), whose ``label`` must say so (``oracle_label``: an example of such a label)."""
    plant = "true" if v is True or v == "True" else v  # YAML's `true` (a boolean, or the schema's string of it)
    plant = choice(plant, "plant", choices, where=where)
    if plant == "true" and "oracle" not in str(label or "").lower():
        raise ControllerError(f"{where}.plant=true is an oracle (it knows each run's drawn plant), so its label "
                              f"must say so: set {where}.label to e.g. {oracle_label!r}")
    return plant
