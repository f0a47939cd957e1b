"""Commands whose options are declared as ``biased_mppi.options.Option``s (``demo``, ``bench`` and each campaign
command's own): their typer parameters, and the check every value passes before the command creates
or runs anything (``Option.check``: choices and minimum; a refused value exits 2 with one line that
names the option)."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence

import typer

from biased_mppi.options import Option

__all__ = ["parameters", "checked", "command"]


def parameters(options: Sequence[Option]) -> list[inspect.Parameter]:
    """The keyword parameters typer reads ``options`` from (an option whose default is None may be left out; a
    minimum is shown in the help)."""
    return [inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY,
                              default=typer.Option(o.default, help=_help(o)),
                              annotation=o.type if o.default is not None else o.type | None)
            for o in options]


def _help(option: Option) -> str:
    return option.help + (f"  [at least {option.minimum:g}]" if option.minimum is not None else "")


def checked(options: Sequence[Option], values: dict) -> dict:
    """``values`` ({name: value}) once every one of ``options`` allows its value; typer.BadParameter otherwise."""
    try:
        for o in options:
            o.check(values[o.name])
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None
    return values


def command(name: str, doc: str, options: Sequence[Option], body: Callable[..., None]) -> Callable[..., None]:
    """The typer command ``name`` (help: ``doc``) that reads ``options`` and calls ``body(**values)`` with them
    checked."""

    def run(**values):
        body(**checked(options, values))

    params = parameters(options)
    run.__signature__ = inspect.Signature(params)
    run.__annotations__ = {p.name: p.annotation for p in params}
    run.__doc__ = doc
    run.__name__ = name
    return run
