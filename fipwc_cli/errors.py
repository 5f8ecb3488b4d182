"""The errors a user can cause. Each carries a one-line message that names the value and the fix;
the CLI prints it as ``Error: ...`` and exits non-zero, without a traceback."""

from __future__ import annotations

from fipwc_cli.config import ConfigError
from fipwc_cli.controllers import ControllerError
from fipwc_cli.results.store import StudyError
from fipwc_cli.study import StudyInterrupted


class UserError(RuntimeError):
    """Any other bad input (paths, options)."""


USER_ERRORS: tuple[type[BaseException], ...] = (ConfigError, ControllerError, StudyError, UserError,
                                                StudyInterrupted)
