"""hetnav's exception family.

Every error a user can cause with an input (a world file, a map, a suite, a CLI argument)
is a :class:`HetnavError` whose message is one line naming the file and the field or line.
The CLI prints that line and exits with code 2.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "GoalOccupied",
    "HetnavError",
    "LocalizationLost",
    "LogFormatError",
    "MapFormatError",
    "ModelError",
    "NoPathFound",
    "OutOfBounds",
    "PlanningError",
    "PlanningTimeout",
    "SimulationError",
    "SpecError",
    "StartOccupied",
    "UsageError",
]


class HetnavError(Exception):
    """Base class. ``str(err)`` is a single line suitable for a user."""

    def __init__(self, message: str) -> None:
        # a one-line message is the contract: fold any line break a caller slipped in, and
        # only those (a file name with two spaces must still read as itself)
        parts = (line.strip() for line in str(message).splitlines())
        super().__init__(" ".join(p for p in parts if p))


class UsageError(HetnavError):
    """A command-line argument or path is wrong."""


class SpecError(HetnavError):
    """A world spec is invalid. The message starts with the file (if any) and the field path,
    e.g. ``office.json: obstacles[3].height: must be > 0, got -0.2``."""

    def __init__(self, field: str, problem: str, *, source: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {problem}")


class ConfigError(HetnavError):
    """A configuration (TOML) key or value is invalid."""


class MapFormatError(HetnavError):
    """A map file (map_server YAML/PGM) is malformed."""


class LogFormatError(HetnavError):
    """A sensor log (CARMEN, JSON scan set, relations, trajectory) is malformed; the message
    names the file and the line or key."""


class ModelError(HetnavError):
    """Model weights are missing, corrupt or do not fit the network."""


class SimulationError(HetnavError):
    """The simulator could not build or step a world."""


class LocalizationLost(HetnavError):
    """The localization belief is too spread to give a pose."""


class PlanningError(HetnavError):
    """Base class of the typed planner failures."""


class StartOccupied(PlanningError):
    """The start cell is not free."""


class GoalOccupied(PlanningError):
    """The goal cell is not free."""


class OutOfBounds(PlanningError):
    """Start or goal lies outside the map."""


class NoPathFound(PlanningError):
    """Start and goal are not connected in free space."""


class PlanningTimeout(PlanningError):
    """The planner ran out of its expansion or time budget."""
