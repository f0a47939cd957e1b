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
