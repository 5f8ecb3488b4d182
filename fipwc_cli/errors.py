"""The errors a user can cause, at the bottom of the package (every layer may raise them; nothing here
imports the package). Each carries a one-line message that names the value and the fix; the CLI catches
:class:`FipwcError` and prints it as ``Error: ...`` with exit code 2, without a traceback.
"""

from __future__ import annotations


class FipwcError(Exception):
    """Base class of every error a user can cause (bad input, a damaged file, an interruption)."""


class ConfigError(FipwcError, ValueError):
    """A bad config value; the message is one line naming the key and the fix."""


class ControllerError(FipwcError, ValueError):
    """A bad controller config; one line naming the value and the fix."""


class PolicyError(ControllerError):
    """A missing, corrupt or unsuitable model file."""


class FeatureError(FipwcError, ValueError):
    """An unknown or malformed ``agent.features`` entry."""


class StudyError(FipwcError, RuntimeError):
    """A stored study that cannot be used (missing, corrupt or inconsistent files)."""


class UserError(FipwcError, RuntimeError):
    """Any other bad input (paths, options)."""


class Interrupted(FipwcError, RuntimeError):
    """A study or a training stopped by Ctrl-C after saving its work; the message is the resume hint."""
