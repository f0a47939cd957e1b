"""Command options declared as data (``Option``): the CLI's ``demo`` and ``bench`` declare theirs so, and so
does each experiment's campaign command (``biased_mppi.paper.registry``); ``cli.options`` turns them into
typer parameters. Standard library only, so that the CLI's ``--help`` stays instant."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

__all__ = ["Option"]


@dataclasses.dataclass(frozen=True)
class Option:
    """A command's option: ``--name`` (underscores become dashes); a campaign command's own ones map to scenario
    options (the CLI's ``demo`` and ``bench`` declare theirs the same way).

    ``to_options(value) -> dict`` gives the scenario options (default: ``{name: value}``); a value of
    None (an option whose default is "the scenario's") adds nothing. ``choices`` are checked before
    anything runs, and so is ``minimum`` (the smallest value a number may take): ``check``. A bool option
    reads ``--x/--no-x``.
    """

    name: str
    type: type
    default: Any
    help: str
    to_options: Callable[[Any], dict] | None = None
    choices: tuple | Callable[[], tuple] | None = None
    minimum: float | None = None

    @property
    def flag(self) -> str:
        """The option on the command line: ``--name`` with dashes."""
        return "--" + self.name.replace("_", "-")

    def allowed(self) -> tuple | None:
        return self.choices() if callable(self.choices) else self.choices

    def check(self, value):
        """``value`` if ``choices`` and ``minimum`` allow it (None always passes), else ValueError naming the flag."""
        if value is None:
            return value
        allowed = self.allowed()
        if allowed is not None and value not in allowed:
            raise ValueError(f"unknown {self.flag} {value!r}; choose from {list(allowed)}")
        if self.minimum is not None and not value >= self.minimum:  # NaN too
            raise ValueError(f"{self.flag} must be at least {self.minimum}, got {value!r}")
        return value

    def options(self, value) -> dict:
        """The scenario options of an allowed ``value`` (``check``; ValueError otherwise)."""
        if self.check(value) is None:
            return {}
        return self.to_options(value) if self.to_options else {self.name: value}
