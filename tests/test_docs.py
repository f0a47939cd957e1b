"""The documentation site builds strictly (``mkdocs build --strict``, as ``make docs`` does): every link and
cross-reference resolves, the API reference renders from the docstrings, every tutorial script under
docs/tutorials/ runs and its figures reach the site, and the committed results are included.

The build runs the tutorials and the tuning sweep (minutes on 2 cores), so these tests are marked ``docs``
and left out of ``make test``; ``make docs-check`` builds the site once (``make docs``) and runs them on it
(``DOCS_SITE=site``), the index page opened in headless Chromium too (CI does this). Skipped when the
``docs`` extra is not installed.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NEEDED = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")


def _missing() -> list[str]:
    missing = []
    for name in NEEDED:
        try:
            found = importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            missing.append(name)
    return missing


def _hook():
    """The docs hook module (docs/_hooks/tutorials.py): which results it includes."""
    spec = importlib.util.spec_from_file_location("docs_tutorials_hook", ROOT / "docs" / "_hooks" / "tutorials.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MISSING = _missing()
TUTORIALS = sorted(p.stem for p in (ROOT / "docs" / "tutorials").glob("*.py"))


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    if os.environ.get("DOCS_SITE"):  # a site ``make docs`` just built
        built = Path(os.environ["DOCS_SITE"]).resolve()
        assert (built / "index.html").is_file(), f"DOCS_SITE={built} holds no built site: run make docs"
        return built
    out = tmp_path_factory.mktemp("docs") / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    env.pop("DOCS_TUTORIAL_CACHE", None)  # run every tutorial
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"),
         "--site-dir", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=3600, check=False,
    )
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-12000:]}"
    return out


pytestmark = [
    pytest.mark.docs,
    pytest.mark.skipif(bool(MISSING), reason=f"the docs extra is not installed (no {', '.join(MISSING)}): "
                                             "pip install -e '.[docs]'"),
]


def test_every_tutorial_ran_and_its_figures_are_in_the_site(site):
    assert {"cartpole", "closed_loop", "vmap", "multiagent", "tuning_sweeps"} <= set(TUTORIALS)
    for name in TUTORIALS:
        figures = list((site / "tutorials" / name).glob("*.png"))
        assert figures, f"tutorial {name} wrote no figure into the site"
        assert all(f.stat().st_size > 1000 for f in figures)
    page = (site / "tutorials" / "cartpole" / "index.html").read_text()
    assert 'src="cartpole.png"' in page and "Biased-MPPI" in page and "/6" in page  # its figure and printed table


def test_the_tuning_guide_includes_the_sweep_it_ran(site):
    page = (site / "tuning" / "index.html").read_text()
    assert "swung up, with ancillary" in page and "fixed lambda" in page  # the generated table, as HTML
    assert 'src="../tutorials/tuning_sweeps/tuning_sweeps.png"' in page


def test_the_reproduction_page_includes_the_committed_results(site):
    page = (site / "reproduction" / "index.html").read_text()
    committed = [Path(name) for name in _hook().committed_results()]
    figures = [name for name in committed if name.suffix in (".png", ".gif")]
    assert any(name.name == "table.md" for name in committed) and figures
    for name in figures:
        assert (site / name).is_file(), f"{name} is not in the site"
    assert "Biased-IA-MPPI" in page  # the crossing's and the canal's tables
    if not any(name.parts[1] == "pendulum" for name in committed):
        assert "Not committed" in page


def test_the_api_reference_is_generated_from_the_docstrings(site):
    core = (site / "api" / "core" / "index.html").read_text()
    for name in ("biased_mppi.core.config.MPPIConfig", "biased_mppi.core.controller.Controller",
                 "biased_mppi.core.temperature.EtaBand", "biased_mppi.core.multiagent.TwoStageController"):
        assert f'id="{name}"' in core, name
    assert "K, all samples per step" in core  # an attribute's docstring, shapes and all
    loop = (site / "api" / "loop" / "index.html").read_text()
    assert 'id="biased_mppi.loop.run_episode"' in loop


def test_the_pages_render_in_chromium_with_no_error(site, tmp_path):
    """Served over the loopback as a reader's browser gets it: every image decodes, no console error, nothing
    fetched from outside the site (the search index is the site's own)."""
    import functools
    import http.server
    import threading

    sys.path.insert(0, str(ROOT / "tests"))
    from browser import check_page, find_chromium

    if find_chromium() is None:
        pytest.skip("no chromium binary (CI installs Debian's chromium: .ci/run)")
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        root = f"http://127.0.0.1:{server.server_address[1]}/"
        pages = ["", "getting-started/", "concepts/", "tuning/", "reproduction/", "architecture/", "cluster/",
                 "api/core/", *(f"tutorials/{name}/" for name in TUTORIALS if name not in ("quickstart",
                                                                                           "tuning_sweeps"))]
        for page in pages:
            shot = tmp_path / (page.strip("/").replace("/", "-") or "index")
            verdict = check_page(root + page, allow=[root], screenshot=shot.with_suffix(".png"))
            assert verdict.ok, (page, verdict.problems)
    finally:
        server.shutdown()
