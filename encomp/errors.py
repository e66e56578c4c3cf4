"""Typed exceptions of encomp-nav.

Every error a user can trigger with bad input derives from :class:`EncompError`
and from the matching built-in (``ValueError``), so ``except ValueError`` keeps
working. Messages name the argument (or file and field) and the bad value.
"""
from __future__ import annotations

__all__ = ["EncompError", "ConfigError", "InputError", "GridError", "GoalError", "ScenarioError"]


class EncompError(Exception):
    """Base class of every error raised by encomp-nav."""


class ConfigError(EncompError, ValueError):
    """A configuration dataclass got an invalid field value."""


class InputError(EncompError, ValueError):
    """An array or argument passed to a function is malformed."""


class GridError(InputError):
    """A grid spec is invalid, or layers / points do not match a grid."""


class GoalError(InputError):
    """A goal is out of reach of the map: farther from the robot than the configured
    maximum distance, or outside the map the caller passed; the message names
    ``goal_xy``, its value and the limit."""


class ScenarioError(EncompError, ValueError):
    """A scenario file is malformed; the message names file, field and value."""

    def __init__(self, file: str, field: str, message: str):
        self.file = str(file)
        self.field = field
        super().__init__(f"{self.file}: field '{field}': {message}")
