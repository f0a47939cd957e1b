"""The package's import graph points downward only, with no cycle: each module imports only modules of
its own layer or of layers below it (``LAYERS``, bottom first; the README's diagram)."""

import ast
from pathlib import Path

import biased_mppi

ROOT = Path(biased_mppi.__file__).parent

# Bottom first. A module belongs to the first entry that is a prefix of its dotted name (after biased_mppi).
LAYERS = [
    # the library
    ["_version", "numerics", "options", "sampling_presets"],  # options: command options as data; sampling_presets:
    # the sampling presets' table (both stdlib only)
    ["core"],  # core.presets: builds the named sampling settings (sampler + plan filter)
    ["loop", "models", "maps", "robot"],  # robot: the control cycle on a robot (no ROS)
    ["ancillary"],
    ["predictors"],  # trajectory: the learned predictor's model and loading (its training is the paper's)
    ["demos"],  # gym_pendulum: the README demo's problem
    ["envs"],  # closed loops against gymnasium environments
    ["experiments", "benchmarking"],  # the campaign engine; the peer benchmark's step timing
    ["ros"],  # the ROS 2 node and adapters (the [ros] extra)
    ["plotting"],  # generic figures and the demo's
    # the paper's reproduction, on top of the library
    ["paper.scenarios"],
    ["paper.predictor_training", "paper.durations"],  # canal episodes as data; the crossing as the speed probe
    ["paper.ros"],  # the thrown-box simulator and campaign on the library's node
    ["paper.plotting"],
    ["paper.reports"],
    ["paper.registry", "paper.reproduce", "paper"],
    # the command line: the library's commands (they import paper lazily: ros, its render), the paper's, the entry
    ["cli.options", "cli.output", "cli.tools", "cli.ros"],
    ["paper.cli"],  # campaign commands, train-predictor, reproduce, report, merge (on cli.options and cli.output)
    ["cli", ""],  # cli: the entry point (biased_mppi.cli and __main__); "": the package itself (lazy re-exports)
]

# The library: every module outside these imports nothing of biased_mppi.paper.
NOT_LIBRARY = ("paper", "cli")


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


def is_library(name: str) -> bool:
    return name != "" and not any(name == p or name.startswith(p + ".") for p in NOT_LIBRARY)


def test_library_imports_nothing_of_the_paper():
    found = [f"{module} imports {target}" for module, targets in graph().items() if is_library(module)
             for target in targets if target == "paper" or target.startswith("paper.")]
    assert not found, "library modules importing the paper:\n" + "\n".join(sorted(found))


def test_the_package_root_imports_nothing_of_the_paper():
    assert not {t for t in imports(ROOT / "__init__.py") if t == "paper" or t.startswith("paper.")}
    assert not [n for n in biased_mppi.__all__ if "paper" in n]


LIBRARY_PACKAGES = ["core", "models", "ancillary", "maps", "loop", "numerics", "options", "sampling_presets", "robot",
                    "demos", "envs", "predictors", "plotting", "experiments", "benchmarking", "ros"]


def test_importing_the_library_loads_no_paper_module():
    # A fresh process: import biased_mppi, touch its lazy re-exports, then every library package (ros only if
    # ROS 2's packages are installed), and look for biased_mppi.paper in sys.modules.
    import subprocess
    import sys

    code = ("import importlib, sys, biased_mppi\n"
            "[getattr(biased_mppi, n) for n in biased_mppi.__all__]\n"
            f"for name in {LIBRARY_PACKAGES!r}:\n"
            "    try:\n"
            "        importlib.import_module('biased_mppi.' + name)\n"
            "    except ImportError as e:\n"
            "        if name != 'ros' or 'rclpy' not in str(e) and 'ROS 2' not in str(e):\n"
            "            raise\n"
            "print(sorted(m for m in sys.modules if m == 'biased_mppi.paper' or m.startswith('biased_mppi.paper.')))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]", res.stdout
