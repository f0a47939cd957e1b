"""The documentation: its pages agree with the tutorial scripts, and the site builds strictly (``mkdocs build
--strict``, as ``make docs`` does): every link and cross-reference resolves, the API reference renders from the
docstrings, every tutorial script under docs/tutorials/ runs and its output and figures reach the site, and the
committed results are included.

The tests of the pages' sources and of the hook's pieces need no site and run with the suite. The build runs
the tutorials and the tuning sweep (minutes on 2 cores), so the tests that read a built site are marked
``docs`` and left out of ``make test``; ``make docs-check`` builds the site once (``make docs``) and runs them
on it (``DOCS_SITE=site``), the pages opened in headless Chromium too (CI does this). Those are skipped when
the ``docs`` extra is not installed.
"""

import functools
import importlib.util
import json
import os
import re
import shutil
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


@functools.cache
def _hook():
    """The docs hook module (docs/_hooks/tutorials.py)."""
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



def needs_site(test):
    """Marks a test that reads the built site: ``docs``, skipped without the docs extra."""
    test = pytest.mark.skipif(bool(MISSING), reason=f"the docs extra is not installed (no {', '.join(MISSING)}): "
                                                    "pip install -e '.[docs]'")(test)
    return pytest.mark.docs(test)


# ---------------------------------------------------------------------------------------------- the sources
def test_the_pages_and_the_tutorial_scripts_agree():
    """What the build checks first (and ``python docs/_hooks/tutorials.py --check`` prints): every code directive
    names a region that exists, its block is the region's code, every region is on a page once, in order."""
    assert _hook().check_sources() == []


def _prose(markdown: str) -> str:
    """A page's text without its fenced blocks and HTML comments."""
    markdown = re.sub(r"^(`{3,})[^\n]*\n.*?^\1[ \t]*$", "", markdown, flags=re.M | re.S)
    return re.sub(r"<!--.*?-->", "", markdown, flags=re.S)


@pytest.mark.parametrize("page", ["getting-started.md", "tuning.md", "gymnasium.md",
                                  *(f"tutorials/{p.name}" for p in sorted((ROOT / "docs" / "tutorials").glob("*.md")))])
def test_a_tutorial_page_holds_its_text_and_its_code(page):
    """Read in a checkout (GitHub), a tutorial page is its text with its code, not a placeholder filled at build
    time."""
    text = (ROOT / "docs" / page).read_text()
    assert len(_prose(text).split()) > 150, f"{page} holds little text of its own"
    blocks = re.findall(r"^<!-- code: (\S+) \S+ -->\n```python\n", text, flags=re.M)
    assert blocks, f"{page} shows no code of a tutorial script"
    for name in set(blocks):
        assert f"<!-- script: {name} -->" in text, f"{page} does not say where {name}.py is"


def _docs_copy(tmp_path, script: str, page: str) -> Path:
    """A docs folder of one page and one script (copies of the real ones), for breaking them."""
    docs = tmp_path / "docs"
    (docs / "tutorials").mkdir(parents=True)
    shutil.copy(ROOT / "docs" / "tutorials" / f"{script}.py", docs / "tutorials")
    (docs / page).parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(ROOT / "docs" / page, docs / page)
    assert _hook().check_sources(docs) == []
    return docs


def test_a_region_renamed_in_the_script_fails_the_check(tmp_path):
    docs = _docs_copy(tmp_path, "cartpole", "tutorials/cartpole.md")
    script = docs / "tutorials" / "cartpole.py"
    script.write_text(script.read_text().replace("# %% lqr\n", "# %% linear-quadratic\n"))
    problems = _hook().check_sources(docs)
    assert any("tutorials/cartpole.md:" in p and "has no region 'lqr'" in p for p in problems), problems
    assert any("region 'linear-quadratic' is shown on no page" in p for p in problems), problems


def test_code_edited_in_the_script_alone_fails_the_check_and_sync_brings_the_page_along(tmp_path):
    docs = _docs_copy(tmp_path, "cartpole", "tutorials/cartpole.md")
    script = docs / "tutorials" / "cartpole.py"
    script.write_text(script.read_text().replace("steps = 120  # 6 s", "steps = 140  # 7 s"))
    problems = _hook().check_sources(docs)
    assert len(problems) == 1 and "differs from docs/tutorials/cartpole.py's region" in problems[0], problems
    assert "--sync" in problems[0]
    page = docs / "tutorials" / "cartpole.md"
    assert _hook().sync_sources(docs) == [page]
    assert _hook().check_sources(docs) == [] and "steps = 140  # 7 s" in page.read_text()
    assert _hook().sync_sources(docs) == []  # nothing left to do


def test_a_page_that_drops_a_block_repeats_a_region_or_reorders_them_fails_the_check(tmp_path):
    docs = _docs_copy(tmp_path, "quickstart", "getting-started.md")
    page = docs / "getting-started.md"
    original = page.read_text()
    block = re.search(r"<!-- code: quickstart config -->\n```python\n.*?\n```\n", original, flags=re.S).group(0)

    page.write_text(original.replace(block, "<!-- code: quickstart config -->\n"))
    assert any("is not followed by the region's code" in p for p in _hook().check_sources(docs))

    page.write_text(original + "\n" + block)
    problems = _hook().check_sources(docs)
    assert any("region 'config' is shown more than once" in p for p in problems), problems

    page.write_text(original.replace(block, "") + "\n" + block)  # config after episode
    assert any("show the regions in the script's order" in p for p in _hook().check_sources(docs))

    page.write_text(original + "\n<!-- tutorial: quickstart -->\n")
    assert any("is retired" in p for p in _hook().check_sources(docs))


def test_a_script_must_be_all_named_regions_and_not_hide_a_module(tmp_path):
    hook = _hook()
    with pytest.raises(hook.SourceError, match="code before the first region"):
        hook.split_regions('"""doc"""\nimport os\n# %% a\nx = 1\n')
    with pytest.raises(hook.SourceError, match="needs a region name"):
        hook.split_regions("# %%\nx = 1\n")
    with pytest.raises(hook.SourceError, match="a second region named 'a'"):
        hook.split_regions("# %% a\nx = 1\n# %% a\ny = 2\n")
    with pytest.raises(hook.SourceError, match="holds no code"):
        hook.split_regions("# %% a\n\n# %% b\ny = 2\n")
    docs = tmp_path / "docs"
    (docs / "tutorials").mkdir(parents=True)
    (docs / "tutorials" / "json.py").write_text("# %% a\nx = 1\n")
    (docs / "page.md").write_text("<!-- code: json a -->\n```python\nx = 1\n```\n")
    assert any("named like the installed module 'json'" in p for p in hook.check_sources(docs))


def test_regions_keep_their_lines_so_a_traceback_points_into_the_script(tmp_path):
    source = '"""Doc."""\n\n# %% first\nimport math\n\n\n# %% second\n\nx = math.sqrt(4)\n\ny = 1 / 0\n'
    regions = _hook().split_regions(source)
    assert [(r["name"], r["code"], r["line"]) for r in regions] == [
        ("first", "import math", 4), ("second", "x = math.sqrt(4)\n\ny = 1 / 0", 9)]
    script = tmp_path / "broken.py"
    script.write_text(source)
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "_hooks" / "tutorials.py"), str(script),
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 1 and f'File "{script}", line 11' in proc.stderr and "ZeroDivisionError" in proc.stderr


def test_a_script_runs_region_by_region_and_each_keeps_its_output_and_files(tmp_path):
    script = tmp_path / "tiny.py"
    script.write_text('# %% one\nprint("hello")\n\n# %% two\nopen("table.md", "w").write("| a |\\n|---|\\n")\n'
                      'print("wrote")\n')
    out = tmp_path / "out"
    subprocess.run([sys.executable, str(ROOT / "docs" / "_hooks" / "tutorials.py"), str(script), str(out)],
                   check=True, timeout=120, capture_output=True)
    record = json.loads((out / "_cells.json").read_text())
    assert [(r["name"], r["stdout"], r["files"]) for r in record["regions"]] == [
        ("one", "hello\n", []), ("two", "wrote\n", ["table.md"])]


def test_tables_of_several_results_folders_are_put_together_from_the_committed_files():
    hook = _hook()
    folders = ["thrown-box/white", "thrown-box/knots"]
    texts = {f: (ROOT / "results" / f / "table.md").read_text() for f in folders}
    merged = hook.results_table(1, folders, texts).splitlines()
    first = [hook.markdown_tables(texts[f])[0] for f in folders]
    assert merged[0] == "| results " + first[0][0] and merged[1].startswith("|---|---")
    assert merged[2:] == [f"| `{f}` {row}" for f, table in zip(folders, first) for row in table[2:]]
    assert len(merged) == 2 + sum(len(t) - 2 for t in first)
    with pytest.raises(ValueError, match="no table 9"):
        hook.results_table(9, folders, texts)
    with pytest.raises(ValueError, match="other columns"):
        hook.results_table(2, ["thrown-box/white", "thrown-box/ros2"],
                           {f: (ROOT / "results" / f / "table.md").read_text() for f in ("thrown-box/white",
                                                                                       "thrown-box/ros2")})
    with pytest.raises(ValueError, match="not committed"):
        hook.results_table(1, ["thrown-box/nowhere"], {})


# ---------------------------------------------------------------------------------------------- the site
@needs_site
def test_every_tutorial_ran_and_its_figures_are_in_the_site(site):
    assert {"cartpole", "closed_loop", "vmap", "multiagent", "tuning_sweeps", "gym_loop"} <= set(TUTORIALS)
    for name in TUTORIALS:
        figures = list((site / "tutorials" / name).glob("*.png"))
        assert figures, f"tutorial {name} wrote no figure into the site"
        assert all(f.stat().st_size > 1000 for f in figures)
    page = (site / "tutorials" / "cartpole" / "index.html").read_text()
    assert 'src="cartpole.png"' in page and "Biased-MPPI" in page and "/6" in page  # its figure and printed table
    assert "&lt;!-- code:" not in page and "code: cartpole" not in page  # every directive was replaced


@needs_site
def test_the_gymnasium_page_shows_the_demo_table_it_computed(site):
    page = (site / "gymnasium" / "index.html").read_text()
    assert 'src="../tutorials/gym_loop/gym_loop.png"' in page
    rows = re.findall(r"<td>(classic MPPI[^<]*|Biased-MPPI[^<]*)</td>\s*<td>(\d+)/10</td>", page)
    assert [name.split()[0] for name, _ in rows] == ["classic", "Biased-MPPI"], rows
    assert "run_gym" in page and "truncated at the end: True" in page  # the text, and a region's output


@needs_site
def test_the_pages_put_committed_tables_together(site):
    page = (site / "thrown-box" / "index.html").read_text()
    for preset in ("white", "halton-sg", "halton", "knots"):
        assert f"<code>thrown-box/{preset}</code>" in page
    robot = (site / "robot" / "index.html").read_text()
    assert "<code>thrown-box/ros2-busy</code>" in robot and "missed deadlines (sum)" in robot


@needs_site
def test_the_tuning_guide_includes_the_sweep_it_ran(site):
    page = (site / "tuning" / "index.html").read_text()
    assert "swung up, with ancillary" in page and "fixed lambda" in page  # the generated table, as HTML
    assert 'src="../tutorials/tuning_sweeps/tuning_sweeps.png"' in page


@needs_site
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


@needs_site
def test_the_api_reference_is_generated_from_the_docstrings(site):
    core = (site / "api" / "core" / "index.html").read_text()
    for name in ("biased_mppi.core.config.MPPIConfig", "biased_mppi.core.controller.Controller",
                 "biased_mppi.core.temperature.EtaBand", "biased_mppi.core.multiagent.TwoStageController"):
        assert f'id="{name}"' in core, name
    assert "K, all samples per step" in core  # an attribute's docstring, shapes and all
    loop = (site / "api" / "loop" / "index.html").read_text()
    assert 'id="biased_mppi.loop.run_episode"' in loop


@needs_site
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
        pages = ["", "getting-started/", "concepts/", "tuning/", "gymnasium/", "reproduction/", "architecture/",
                 "cluster/", "api/core/",
                 *(f"tutorials/{page.stem}/" for page in sorted((ROOT / "docs" / "tutorials").glob("*.md")))]
        for page in pages:
            shot = tmp_path / (page.strip("/").replace("/", "-") or "index")
            verdict = check_page(root + page, allow=[root], screenshot=shot.with_suffix(".png"))
            assert verdict.ok, (page, verdict.problems)
    finally:
        server.shutdown()
