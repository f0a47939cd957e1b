"""The README's usage example runs and does what it says."""

import pathlib
import re

import numpy as np

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs_and_reaches_the_goal():
    code = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)[0]
    scope: dict = {}
    exec(compile(code.replace("print(", "(lambda *a, **k: None)("), "README.md", "exec"), scope)
    assert abs(float(scope["episode"].states[-1, 0]) - 1.0) < 0.05
    assert np.isfinite(np.asarray(scope["u"])).all()


def test_the_commands_and_options_the_readme_shows_exist():
    """README and --help cannot drift: every `biased-mppi CMD [SUBCMD] [--option ...]` in the README's command
    table is a command whose --help lists each option shown."""
    from typer.testing import CliRunner

    from biased_mppi.cli import app

    table = README.read_text().split("## Command line", 1)[1].split("\n## ", 1)[0]
    shown = re.findall(r"^\| `biased-mppi ((?:[a-z-]+ ?)+)([^`]*)`", table, re.M)
    assert len(shown) >= 8, shown
    runner = CliRunner()
    for command, rest in shown:
        words = command.split()  # a command and its subcommand: `biased-mppi ros thrown-box ...`
        res = runner.invoke(app, [*words, "--help"])
        assert res.exit_code == 0, (command, res.output)
        for option in re.findall(r"--[a-z][a-z-]*", rest):
            assert option in res.output, f"README shows `biased-mppi {command} {option}`, its --help does not"
