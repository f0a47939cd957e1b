"""The package's import graph points downward only, with no cycle: each module imports only modules of
its own layer or of layers below it (``LAYERS``, bottom first; the README's diagram)."""

import ast
from pathlib import Path

import biased_mppi

ROOT = Path(biased_mppi.__file__).parent

# Bottom first. A module belongs to the first entry that is a prefix of its dotted name (after biased_mppi).
LAYERS = [
    ["_version", "numerics"],
    ["core"],
    ["loop", "models", "maps", "robot"],  # robot: the control cycle on a robot (no ROS)
    ["ancillary"],
    ["predictors.trajectory"],
    ["scenarios"],
    ["envs"],  # closed loops against gymnasium environments
    ["predictors", "experiments", "benchmarking"],  # predictors.training builds data from the canal scenario
    ["ros"],  # the ROS 2 node, simulator and campaign (the [ros] extra): scenarios and experiments below it
    ["plotting"],
    ["reports"],
    ["paper"],
    ["cli", ""],  # "" is the package itself (biased_mppi/__init__.py re-exports the core), and only it
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(name: str) -> int:
    best, best_len = None, -1
    for i, entries in enumerate(LAYERS):
        for entry in entries:
            if (name == entry or (entry and name.startswith(entry + "."))) and len(entry) > best_len:
                best, best_len = i, len(entry)
    assert best is not None, f"{name} is in no layer: add it to LAYERS"
    return best


def imports(path: Path) -> set[str]:
    """Modules of biased_mppi that ``path`` imports (anywhere in it, lazy imports included)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("biased_mppi")}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("biased_mppi"):
            # from PACKAGE import name: the submodule PACKAGE.name if there is one, else PACKAGE itself
            folder = ROOT.joinpath(*node.module.split(".")[1:])
            for a in node.names:
                sub = (folder / f"{a.name}.py").exists() or (folder / a.name / "__init__.py").exists()
                found.add(f"{node.module}.{a.name}" if sub else node.module)
    return {name.removeprefix("biased_mppi").lstrip(".") for name in found}


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports(p) for p in ROOT.rglob("*.py")}


def test_no_upward_import():
    upward = []
    for module, targets in graph().items():
        for target in targets:
            if layer_of(target) > layer_of(module):
                upward.append(f"{module or 'biased_mppi'} (layer {layer_of(module)}) imports {target or 'biased_mppi'} "
                              f"(layer {layer_of(target)})")
    assert not upward, "upward imports:\n" + "\n".join(sorted(upward))


def test_no_import_cycle():
    g = graph()
    modules = set(g)

    def resolve(target):  # an import of a package counts as an import of its __init__
        return target if target in modules else None

    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(filter(None, map(resolve, g[m]))):
            if t == m or (t == "" and m != ""):
                continue  # a module naming its own package root for a re-export
            if state.get(t) == 1:
                cycle = stack[stack.index(t):] + [t]
                raise AssertionError("import cycle: " + " -> ".join(x or "biased_mppi" for x in cycle))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(modules):
        if m not in state:
            visit(m)


def test_every_module_has_a_layer():
    for module in graph():
        layer_of(module)
