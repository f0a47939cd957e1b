"""MkDocs hook: the tutorials' code runs at build time, and its output and figures go into the pages.

A tutorial is two files. Its text lives in a Markdown page (``docs/tutorials/NAME.md``, or any page
under ``docs/``): prose, readable as it is in a checkout. Its code lives in ``docs/tutorials/NAME.py``,
a plain script split into named regions::

    \"\"\"A docstring for the script's reader (not shown on the page).\"\"\"

    # %% model
    import jax
    ...

    # %% cost
    ...

Every line after the docstring belongs to a region (``# %% NAME``, NAME of ``[a-z0-9_-]``, unique in
the script). The page shows a region where it holds the directive and, right under it, a copy of the
region's code in a fenced block (what a reader of the raw page sees)::

    <!-- code: NAME REGION -->
    ```python
    ...the region's code, exactly...
    ```

The build replaces the two with the region's code, what the region printed and the figures (PNG, GIF)
it wrote. ``check_sources`` is the contract between pages and scripts, and a build with a broken one
fails before any script runs: every directive names a region that exists, its block equals the
region's code, every region is shown exactly once, and a page shows a script's regions in the script's
order (so the page, read top to bottom, is the script). ``python docs/_hooks/tutorials.py --sync``
rewrites the blocks from the scripts after the code was edited.

Other directives a page may hold (each alone on a line):

    <!-- script: NAME -->              a note linking docs/tutorials/NAME.py, with the seconds it ran
    <!-- tutorial-file: NAME FILE -->  the Markdown file FILE that the script NAME wrote, inlined
    <!-- results: DIR -->              the committed results/DIR: its table.md (headings demoted),
                                       its figures (PNG) and links to its animations (GIF)
    <!-- results-table: N DIR... -->   the N-th table (1 = the first) of each results/DIR/table.md,
                                       one table with a first column naming the folder

Every ``docs/tutorials/*.py`` is executed once per build, each in its own Python process (the
interpreter that runs mkdocs), in a fresh folder that is its working directory, two at a time
(``DOCS_TUTORIAL_JOBS`` to change it; ``DOCS_TUTORIAL_CACHE=DIR`` reuses the outputs of unchanged
scripts while writing the docs, see ``run_script``); a script that fails fails the build (``PluginError``
with the end of its traceback). What each region prints and the files it writes (PNG figures,
Markdown tables) are recorded per region. Files reach the site as generated files
(``tutorials/NAME/FILE``, ``results/DIR/FILE``), so the links to them are checked like any other by
``mkdocs build --strict``.

Run alone, ``python docs/_hooks/tutorials.py SCRIPT OUTDIR`` executes one script the way the build
does and writes ``OUTDIR/_cells.json``; ``python docs/_hooks/tutorials.py --check`` reports what
``check_sources`` finds (exit 1 if anything), ``--sync`` rewrites the code blocks of the pages.
"""

from __future__ import annotations

import ast
import concurrent.futures
import contextlib
import hashlib
import importlib.util
import io
import json
import logging
import os
import posixpath
import re
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

log = logging.getLogger("mkdocs.hooks.tutorials")

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
TUTORIALS = DOCS / "tutorials"
RESULTS = ROOT / "results"
CELLS_FILE = "_cells.json"
TIMEOUT_S = 900  # per script; a hung script fails the build instead of stalling it
OUTPUT_SUFFIXES = (".png", ".md", ".csv", ".json", ".gif")
DIRECTIVE = re.compile(r"^<!--[ \t]*(script|tutorial-file|results|results-table):[ \t]*(\S+)((?:[ \t]+\S+)*?)[ \t]*-->"
                       r"[ \t]*$", re.MULTILINE)
# a code directive and the fenced block right under it (the page's copy of the region)
CODE = re.compile(r"^<!--[ \t]*code:[ \t]*(?P<args>[^\n]*?)[ \t]*-->[ \t]*\n"
                  r"(?:(?P<fence>`{3,})python[ \t]*\n(?P<body>.*?)\n(?P=fence)[ \t]*$)?",
                  re.MULTILINE | re.DOTALL)
REGION = re.compile(r"^# %%(?P<rest>.*)$")
REGION_NAME = re.compile(r"[a-z0-9][a-z0-9_-]*")
RETIRED = re.compile(r"^<!--[ \t]*tutorial:[ \t]*(\S+)[ \t]*-->", re.MULTILINE)

_runs: dict[str, dict] = {}  # script name -> {"regions": {name: record}, "paths": {file: uri}, "seconds": s}
_results: dict[str, dict] = {}  # results dir -> {"table": text or None, "figures": [...], "animations": [...]}
_workdir: tempfile.TemporaryDirectory | None = None


# ---------------------------------------------------------------------------------------------- regions
class SourceError(ValueError):
    """A tutorial script that does not follow the region format (module docstring)."""


def split_regions(source: str) -> list[dict]:
    """The regions of a tutorial script: [{"name", "code", "line"}] in file order, ``code`` without its
    leading and trailing blank lines, ``line`` the 1-based line of its first code line. Raises
    ``SourceError`` for code outside a region, a region without a valid name, a repeated name or a
    region with no code."""
    lines = source.splitlines()
    tree = ast.parse(source)
    first = tree.body[0] if tree.body else None
    start = 0
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        start = first.end_lineno
    regions, current = [], None
    for number, line in enumerate(lines[start:], start=start + 1):
        match = REGION.match(line)
        if match:
            name = match.group("rest").strip()
            if not REGION_NAME.fullmatch(name):
                raise SourceError(f"line {number}: {line!r} needs a region name of [a-z0-9_-] ('# %% model')")
            if any(r["name"] == name for r in regions):
                raise SourceError(f"line {number}: a second region named {name!r}")
            current = {"name": name, "lines": [], "first": number + 1}
            regions.append(current)
        elif current is None:
            if line.strip():
                raise SourceError(f"line {number}: code before the first region ('# %% NAME' line)")
        else:
            current["lines"].append(line)
    out = []
    for region in regions:
        body = region["lines"]
        lead = next((i for i, line in enumerate(body) if line.strip()), None)
        if lead is None:
            raise SourceError(f"region {region['name']!r} holds no code")
        trail = max(i for i, line in enumerate(body) if line.strip())
        out.append({"name": region["name"], "code": "\n".join(body[lead:trail + 1]), "line": region["first"] + lead})
    return out


def _shadows(name: str) -> bool:
    """Whether a script ``name``.py would hide an importable top-level module of that name."""
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _pages(docs: Path) -> list[Path]:
    return sorted(p for p in docs.rglob("*.md") if "_hooks" not in p.relative_to(docs).parts)


def _first_difference(a: str, b: str) -> int:
    for number, (x, y) in enumerate(zip(a.splitlines(), b.splitlines()), start=1):
        if x != y:
            return number
    return min(len(a.splitlines()), len(b.splitlines())) + 1


def check_sources(docs: Path = DOCS) -> list[str]:
    """What is wrong between the pages under ``docs`` and the scripts ``docs/tutorials/*.py``: one
    sentence per problem (module docstring), none when they agree."""
    tutorials = docs / "tutorials"
    problems, scripts = [], {}
    for script in sorted(tutorials.glob("*.py")):
        try:
            scripts[script.stem] = split_regions(script.read_text())
        except (SourceError, SyntaxError) as error:
            problems.append(f"{script.relative_to(docs.parent)}: {error}")
        if _shadows(script.stem):
            problems.append(f"{script.relative_to(docs.parent)}: named like the installed module {script.stem!r}, "
                            f"which it would hide from its own imports (its folder comes first on sys.path): rename it")
    shown: dict[tuple[str, str], list[str]] = {}
    for page in _pages(docs):
        text, where = page.read_text(), str(page.relative_to(docs.parent))
        for match in RETIRED.finditer(text):
            problems.append(f"{where}: <!-- tutorial: {match.group(1)} --> is retired: the page holds the text and a "
                            f"<!-- code: {match.group(1)} REGION --> per region of the script")
        last: dict[str, int] = {}
        for match in CODE.finditer(text):
            args = match.group("args").split()
            line = text.count("\n", 0, match.start()) + 1
            if len(args) != 2:
                problems.append(f"{where}:{line}: <!-- code: {match.group('args')} --> needs a script and a region "
                                f"(<!-- code: NAME REGION -->)")
                continue
            name, region = args
            if name not in scripts:
                if not (tutorials / f"{name}.py").is_file():
                    problems.append(f"{where}:{line}: no script docs/tutorials/{name}.py")
                continue
            names = [r["name"] for r in scripts[name]]
            if region not in names:
                problems.append(f"{where}:{line}: docs/tutorials/{name}.py has no region {region!r} (it has: "
                                f"{', '.join(names)})")
                continue
            shown.setdefault((name, region), []).append(f"{where}:{line}")
            index = names.index(region)
            if index < last.get(name, -1):
                problems.append(f"{where}:{line}: region {region!r} of {name}.py comes before "
                                f"{names[last[name]]!r} in the script: show the regions in the script's order")
            last[name] = index
            code = scripts[name][index]["code"]
            if match.group("fence") is None:
                problems.append(f"{where}:{line}: <!-- code: {name} {region} --> is not followed by the region's "
                                f"code in a ```python block (python docs/_hooks/tutorials.py --sync writes it)")
            elif match.group("body") != code:
                differs = _first_difference(match.group("body"), code)
                problems.append(f"{where}:{line}: the code under <!-- code: {name} {region} --> differs from "
                                f"docs/tutorials/{name}.py's region (line {differs} of the block): run "
                                f"python docs/_hooks/tutorials.py --sync")
    for name, regions in scripts.items():
        for region in regions:
            places = shown.get((name, region["name"]), [])
            if not places:
                problems.append(f"docs/tutorials/{name}.py: region {region['name']!r} is shown on no page (add "
                                f"<!-- code: {name} {region['name']} --> where it belongs)")
            elif len(places) > 1:
                problems.append(f"docs/tutorials/{name}.py: region {region['name']!r} is shown more than once: "
                                f"{', '.join(places)}")
    return problems


def sync_sources(docs: Path = DOCS) -> list[Path]:
    """Rewrite the code block under every code directive of the pages under ``docs`` from the region it
    names (adding the block where it is missing); returns the pages that changed. Directives that name
    no region are left for ``check_sources`` to report."""
    scripts = {}
    for script in sorted((docs / "tutorials").glob("*.py")):
        with contextlib.suppress(SourceError, SyntaxError):
            scripts[script.stem] = {r["name"]: r["code"] for r in split_regions(script.read_text())}
    changed = []
    for page in _pages(docs):
        text = page.read_text()

        def rewrite(match):
            args = match.group("args").split()
            if len(args) != 2 or args[1] not in scripts.get(args[0], {}):
                return match.group(0)
            block = _fence(scripts[args[0]][args[1]], "python")
            return f"<!-- code: {args[0]} {args[1]} -->\n{block}"

        new = CODE.sub(rewrite, text)
        if new != text:
            page.write_text(new)
            changed.append(page)
    return changed


# ---------------------------------------------------------------------------------------------- running
def execute(script: Path, outdir: Path) -> None:
    """Run ``script`` region by region in ``outdir`` (its working directory) and write ``_cells.json``."""
    import matplotlib

    matplotlib.use("Agg")
    regions = split_regions(script.read_text())
    outdir.mkdir(parents=True, exist_ok=True)
    os.chdir(outdir)
    sys.path.insert(0, str(script.parent))
    namespace = {"__name__": "__main__", "__file__": str(script)}
    seen = {}
    records = []
    for region in regions:
        buffer = io.StringIO()
        started = time.perf_counter()
        code = compile("\n" * (region["line"] - 1) + region["code"], str(script), "exec")
        with contextlib.redirect_stdout(buffer):
            try:
                exec(code, namespace)  # noqa: S102 -- the point of the hook: run the tutorial
            except Exception:  # noqa: BLE001 -- reported with its traceback, then exit 1
                sys.stdout.write(buffer.getvalue())
                traceback.print_exc()
                sys.exit(1)
        written = []
        for path in sorted(outdir.iterdir()):
            if path.name == CELLS_FILE or path.suffix not in OUTPUT_SUFFIXES:
                continue
            stamp = path.stat().st_mtime_ns
            if seen.get(path.name) != stamp:
                seen[path.name] = stamp
                written.append(path.name)
        records.append({**region, "stdout": buffer.getvalue(), "files": written,
                        "seconds": time.perf_counter() - started})
    (outdir / CELLS_FILE).write_text(json.dumps({"regions": records}))

def run_script(script: Path, outdir: Path) -> dict:
    """Execute one tutorial in a child process; PluginError (with the traceback) if it fails.

    With ``DOCS_TUTORIAL_CACHE=DIR`` (for writing the docs, never in CI) a script whose text has not
    changed since it last ran is not run again: its outputs are copied from DIR. The cache does not
    see changes to the library, so a stale page is possible; leave it unset to run everything."""
    from mkdocs.exceptions import PluginError

    cache = os.environ.get("DOCS_TUTORIAL_CACHE")
    if cache:
        digest = hashlib.sha256(script.read_bytes()).hexdigest()[:16]
        cached = Path(cache) / f"{script.stem}-{digest}"
        if (cached / CELLS_FILE).is_file():
            shutil.copytree(cached, outdir, dirs_exist_ok=True)
            record = json.loads((outdir / CELLS_FILE).read_text())
            log.info("tutorial %s: outputs from the cache %s", script.name, cached)
            return record

    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT / "src"), os.environ.get("PYTHONPATH", "")) if p)}
    started = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, __file__, str(script), str(outdir)], env=env, cwd=str(ROOT),
                              capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired as exc:
        raise PluginError(f"tutorial {script.name} did not finish within {TIMEOUT_S} s") from exc
    seconds = time.perf_counter() - started
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-40:])
        raise PluginError(f"tutorial {script.relative_to(ROOT)} failed (exit {proc.returncode}):\n{tail}")
    record = json.loads((outdir / CELLS_FILE).read_text())
    record["seconds"] = seconds
    (outdir / CELLS_FILE).write_text(json.dumps(record))
    if cache:
        shutil.copytree(outdir, cached, dirs_exist_ok=True)
    log.info("tutorial %s ran in %.1f s", script.name, seconds)
    return record


# ---------------------------------------------------------------------------------------------- results
def committed_results() -> list[str]:
    """The files under results/ that git tracks (relative to the repository); every file when git or the
    repository is not there."""
    try:
        proc = subprocess.run(["git", "ls-files", "results"], cwd=str(ROOT), capture_output=True, text=True,
                              check=True, timeout=60)
        names = proc.stdout.split()
    except (OSError, subprocess.SubprocessError):
        names = []
    if not names:
        names = [str(p.relative_to(ROOT)) for p in RESULTS.rglob("*") if p.is_file()]
    return sorted(n for n in names if (ROOT / n).is_file())


def markdown_tables(markdown: str) -> list[list[str]]:
    """The pipe tables of a Markdown text, in order, each as its lines (header, rule, rows)."""
    tables, current = [], []
    for line in markdown.splitlines() + [""]:
        if line.startswith("|"):
            current.append(line.rstrip())
        elif current:
            if len(current) >= 2 and re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", current[1].replace(" ", "")):
                tables.append(current)
            current = []
    return tables


def results_table(number: int, folders: list[str], tables: dict[str, str | None]) -> str:
    """Table ``number`` (1-based) of each folder's table.md (``tables``: folder -> its text, None when the
    folder has none) as one table whose first column names the folder. ValueError when a folder has no
    such table or the tables' headers differ."""
    header, rows = None, []
    for folder in folders:
        text = tables.get(folder)
        if text is None:
            raise ValueError(f"results/{folder}/table.md is not committed")
        found = markdown_tables(text)
        if not 1 <= number <= len(found):
            raise ValueError(f"results/{folder}/table.md has {len(found)} table(s), no table {number}")
        table = found[number - 1]
        if header is None:
            header = table[:2]
        elif table[:1] != header[:1]:
            raise ValueError(f"table {number} of results/{folder}/table.md has other columns than "
                             f"results/{folders[0]}/table.md's: {table[0]} against {header[0]}")
        rows += [f"| `{folder}` {row}" for row in table[2:]]
    return "\n".join([f"| results {header[0]}", f"|---{header[1]}", *rows])


# ---------------------------------------------------------------------------------------------- hooks
UNRESOLVED = re.compile(r"from \S*src/biased_mppi/\S*: .*Could not find cross-reference target '([^']*)'$")


class ShapeNotation(logging.Filter):
    """A docstring's shape notation (``nu = [u, v, r] [3]``) reads as a Markdown reference link
    (``[text][label]``), which autorefs reports as a missing cross-reference. A label that is not a
    dotted Python path (``3``, ``v, r``) is notation, not a link: logged as info. A dotted one
    (``biased_mppi.core.Controlr``) is a real broken reference and stays a warning."""

    def filter(self, record):
        match = UNRESOLVED.search(record.getMessage())
        if match and not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)+", match.group(1)):
            record.levelno, record.levelname = logging.INFO, "INFO"
            record.msg, record.args = f"{record.getMessage()} (shape notation, not a link)", ()
        return True


def on_config(config):
    names = [name for name in logging.Logger.manager.loggerDict if name.startswith("mkdocs.plugins.mkdocs_autorefs")]
    for name in {*names, "mkdocs.plugins.mkdocs_autorefs._internal.plugin"}:
        logger = logging.getLogger(name)
        if not any(isinstance(f, ShapeNotation) for f in logger.filters):
            logger.addFilter(ShapeNotation())
    return config


def on_files(files, config):
    from mkdocs.exceptions import PluginError
    from mkdocs.structure.files import File

    global _workdir
    problems = check_sources(Path(config["docs_dir"]))
    if problems:
        raise PluginError("the pages and the tutorial scripts disagree:\n  " + "\n  ".join(problems))
    _runs.clear()
    _results.clear()
    _workdir = tempfile.TemporaryDirectory(prefix="biased-mppi-docs-")
    started = time.perf_counter()
    scripts = sorted(TUTORIALS.glob("*.py"))
    jobs = max(1, int(os.environ.get("DOCS_TUTORIAL_JOBS", min(2, os.cpu_count() or 1))))
    # the longest first (file size as the guess), so that the last to finish is a short one
    order = sorted(scripts, key=lambda p: -p.stat().st_size)
    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {script: pool.submit(run_script, script, Path(_workdir.name) / script.stem) for script in order}
        records = {script: future.result() for script, future in futures.items()}
    for script in scripts:
        outdir = Path(_workdir.name) / script.stem
        record = records[script]
        record["paths"] = {}
        for path in sorted(outdir.iterdir()):
            if path.name == CELLS_FILE or path.suffix not in OUTPUT_SUFFIXES:
                continue
            uri = f"tutorials/{script.stem}/{path.name}"
            record["paths"][path.name] = uri
            if path.suffix in (".png", ".gif", ".csv", ".json"):
                files.append(File.generated(config, uri, abs_src_path=str(path)))
        _runs[script.stem] = record
    for name in committed_results():
        rel = Path(name).relative_to("results")
        folder, suffix = str(rel.parent), rel.suffix
        entry = _results.setdefault(folder, {"table": None, "figures": [], "animations": []})
        if rel.name == "table.md":
            entry["table"] = (ROOT / name).read_text()
        elif suffix in (".png", ".gif"):
            uri = f"results/{rel.as_posix()}"
            files.append(File.generated(config, uri, abs_src_path=str(ROOT / name)))
            entry["figures" if suffix == ".png" else "animations"].append(uri)
    log.info("%d tutorials ran in %.1f s (%d at a time); %d results folders found", len(_runs),
             time.perf_counter() - started, jobs, len(_results))
    return files


def on_post_build(config):
    global _workdir
    if _workdir is not None:
        _workdir.cleanup()
        _workdir = None


def _relative(uri: str, page) -> str:
    return posixpath.relpath(uri, posixpath.dirname(page.file.src_uri) or ".")


def _fence(text: str, language: str) -> str:
    ticks = "```"
    while ticks in text:
        ticks += "`"
    return f"{ticks}{language}\n{text.rstrip()}\n{ticks}"


def _render_region(name: str, region: str, page) -> str:
    record = _runs[name]
    cell = next(c for c in record["regions"] if c["name"] == region)
    parts = [_fence(cell["code"], "python")]
    if cell["stdout"].strip():
        parts.append(_fence(cell["stdout"], "text"))
    for file in cell["files"]:
        if file.endswith((".png", ".gif")):
            parts.append(f"![{Path(file).stem}]({_relative(record['paths'][file], page)})")
    return "\n\n".join(parts)


def _render_script_note(name: str, page) -> str:
    record = _runs[name]
    return (f'!!! note "Run it yourself"\n    The code on this page is [`docs/tutorials/{name}.py`]'
            f"({_relative(f'tutorials/{name}.py', page)}), a plain script: `python docs/tutorials/{name}.py` "
            f"writes the figures below into the current folder. It ran while this page was built, in "
            f"{record['seconds']:.0f} s.")


def _demote(markdown: str, levels: int = 3) -> str:
    """A results table inside a section: its title (the first level-1 heading) in bold, out of the table of
    contents; its other headings ``levels`` deeper."""
    markdown = re.sub(r"^# (.+)$", r"**\1**", markdown, count=1, flags=re.MULTILINE)
    return re.sub(r"^(#+) ", lambda m: "#" * min(6, len(m.group(1)) + levels) + " ", markdown, flags=re.MULTILINE)


def _render_results(folder: str, page) -> str:
    entry = _results.get(folder)
    if entry is None:
        return (f'!!! warning "Not committed"\n    No results of this experiment are committed (`results/{folder}/` '
                f"is absent); the command above makes them.")
    parts = []
    if entry["table"]:
        parts.append(_demote(entry["table"]))
    for uri in entry["figures"]:
        parts.append(f"![{Path(uri).stem}]({_relative(uri, page)})")
    if entry["animations"]:
        links = ", ".join(f"[{Path(uri).name}]({_relative(uri, page)})" for uri in entry["animations"])
        parts.append(f"Animations: {links}.")
    return "\n\n".join(parts)


def on_page_markdown(markdown, page, config, files):
    from mkdocs.exceptions import PluginError

    def code(match):
        name, region = match.group("args").split()  # check_sources has checked the rest
        return _render_region(name, region, page)

    def expand(match):
        kind, name, extra = match.group(1), match.group(2), match.group(3).split()
        if kind == "results":
            return _render_results(name.strip("/"), page)
        if kind == "results-table":
            try:
                return results_table(int(name), [f.strip("/") for f in extra],
                                     {folder: entry["table"] for folder, entry in _results.items()})
            except ValueError as error:
                raise PluginError(f"{page.file.src_uri}: {match.group(0).strip()}: {error}") from None
        if name not in _runs:
            raise PluginError(f"{page.file.src_uri}: no tutorial docs/tutorials/{name}.py")
        if kind == "script":
            return _render_script_note(name, page)
        path = Path(_workdir.name) / name / (extra[0] if extra else "")
        if len(extra) != 1 or not path.is_file():
            raise PluginError(f"{page.file.src_uri}: tutorial {name} wrote no file {' '.join(extra)!r}")
        return path.read_text()

    return DIRECTIVE.sub(expand, CODE.sub(code, markdown))


def main(argv: list[str]) -> int:
    if argv[:1] == ["--check"]:
        problems = check_sources()
        print("\n".join(problems) or "the pages and the tutorial scripts agree")
        return 1 if problems else 0
    if argv[:1] == ["--sync"]:
        for page in sync_sources():
            print(f"rewrote the code blocks of {page.relative_to(ROOT)}")
        problems = check_sources()
        print("\n".join(problems))
        return 1 if problems else 0
    if len(argv) == 2:
        execute(Path(argv[0]).resolve(), Path(argv[1]).resolve())
        return 0
    print("usage: python docs/_hooks/tutorials.py SCRIPT OUTDIR | --check | --sync", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
