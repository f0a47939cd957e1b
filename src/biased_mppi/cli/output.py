"""What every command prints through: one console, errors in one line, tables that survive a pipe.

On a terminal, rich draws tables and Markdown; when the output is piped or captured it is not cut
at 80 columns: tables print as Markdown pipe tables and Markdown as its source text.
"""

from __future__ import annotations

import os
import sys
from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

__all__ = ["console", "fail", "show_table", "show_markdown", "duration", "parse_ints", "parse_names", "default_jobs"]

console = Console(soft_wrap=not sys.stdout.isatty())


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``error: message`` on one line and exit with ``code`` (2: bad input or settings)."""
    console.print(f"[red]error:[/red] {escape(str(message))}", soft_wrap=True)
    raise typer.Exit(code)


def _cell(renderable) -> str:
    return str(renderable).replace("|", "\\|").replace("\n", " ")


def show_table(table: Table) -> None:
    """The table: drawn on a terminal, as a Markdown pipe table (never cut) otherwise."""
    if console.is_terminal:
        console.print(table)
        return
    columns = table.columns
    lines = [f"**{table.title}**", ""] if table.title else []
    lines.append("| " + " | ".join(_cell(c.header) for c in columns) + " |")
    lines.append("|" + "|".join("---" for _ in columns) + "|")
    for i in range(table.row_count):
        lines.append("| " + " | ".join(_cell(c._cells[i]) for c in columns) + " |")
    console.print("\n".join(lines), markup=False, highlight=False, soft_wrap=True)


def show_markdown(text: str) -> None:
    """Markdown rendered on a terminal, its source text otherwise."""
    if console.is_terminal:
        from rich.markdown import Markdown

        console.print(Markdown(text))
    else:
        console.print(text, markup=False, highlight=False, soft_wrap=True)


def duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def parse_ints(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise typer.BadParameter(f"{what} must be comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise typer.BadParameter(f"{what} must be positive integers, got {text!r}")
    return values


def parse_names(text: str) -> list[str]:
    return [m.strip() for m in text.split(",") if m.strip()]


def renamed_methods(methods: list[str], legacy: dict[str, str], flag: str = "--methods") -> list[str]:
    """``methods`` with every legacy name ({legacy name: method}, a scenario's ``legacy_methods``) replaced by
    the method's name, each replacement said in one line (the old names stay accepted)."""
    for old in dict.fromkeys(m for m in methods if m in legacy):
        console.print(f"[yellow]{flag} {old} is now called {legacy[old]}; running {legacy[old]}[/yellow]")
    return [legacy.get(m, m) for m in methods]


def default_jobs() -> int:
    return max(1, os.cpu_count() or 1)
