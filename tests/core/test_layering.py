"""The core sits at the bottom: none of its modules imports a layer above it."""

import ast
import pathlib

import biased_mppi

PACKAGE = pathlib.Path(biased_mppi.__file__).parent
ABOVE_CORE = ("models", "maps", "ancillary", "predictors", "scenarios", "experiments", "reports", "paper",
              "plotting", "cli", "loop", "benchmarking")


def imported_modules(path: pathlib.Path) -> set[str]:
    """Every ``biased_mppi...`` module a file imports (anywhere in it, function bodies included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return {n for n in names if n.startswith("biased_mppi.")}


def upward(path: pathlib.Path, above: tuple[str, ...]) -> list[str]:
    return sorted(n for n in imported_modules(path) if n.split(".")[1] in above)


def test_core_imports_nothing_above_it():
    bad = {str(p.relative_to(PACKAGE)): upward(p, ABOVE_CORE) for p in (PACKAGE / "core").glob("*.py")}
    assert {k: v for k, v in bad.items() if v} == {}
