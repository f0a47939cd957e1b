"""MkDocs hook: run the tutorial scripts at build time and put their figures and outputs into the site.

Every ``docs/tutorials/*.py`` is executed once per build, each in its own Python process (the
interpreter that runs mkdocs), in a fresh folder that is its working directory, two at a time
(``DOCS_TUTORIAL_JOBS`` to change it; ``DOCS_TUTORIAL_CACHE=DIR`` reuses the outputs of unchanged
scripts while writing the docs, see ``run_script``); a script that fails fails the build (``PluginError`` with the
end of its traceback). A script is a plain Python file
split into cells by ``# %%`` lines: the comment block right after a ``# %%`` line is the cell's
Markdown, the rest its code; the module docstring is the introduction. What a cell prints and the
files it writes (PNG figures, Markdown tables) are recorded per cell.

Directives a page may hold (each alone on a line):

    <!-- tutorial: NAME -->            the script docs/tutorials/NAME.py rendered: text, code, the
                                       output and the figures of every cell
    <!-- tutorial-file: NAME FILE -->  the Markdown file FILE that the script NAME wrote, inlined
    <!-- results: DIR -->              the committed results/DIR: its table.md (headings demoted),
                                       its figures (PNG) and links to its animations (GIF)

Files reach the site as generated files (``tutorials/NAME/FILE``, ``results/DIR/FILE``), so the
links to them are checked like any other by ``mkdocs build --strict``.

Run alone, ``python docs/_hooks/tutorials.py SCRIPT OUTDIR`` executes one script the way the build
does and writes ``OUTDIR/_cells.json``.
"""

from __future__ import annotations

import ast
import concurrent.futures
import contextlib
import hashlib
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
TUTORIALS = ROOT / "docs" / "tutorials"
RESULTS = ROOT / "results"
CELLS_FILE = "_cells.json"
TIMEOUT_S = 900  # per script; a hung script fails the build instead of stalling it
OUTPUT_SUFFIXES = (".png", ".md", ".csv", ".json", ".gif")
DIRECTIVE = re.compile(r"^<!--\s*(tutorial|tutorial-file|results):\s*(\S+)(?:\s+(\S+))?\s*-->\s*$", re.MULTILINE)

_runs: dict[str, dict] = {}  # script name -> {"cells": [...], "files": {name: path}, "seconds": s}
_results: dict[str, dict] = {}  # results dir -> {"table": text or None, "figures": [...], "animations": [...]}
_workdir: tempfile.TemporaryDirectory | None = None


# ---------------------------------------------------------------------------------------------- cells
def split_cells(source: str) -> tuple[str, list[dict]]:
    """(introduction Markdown, cells [{"markdown", "code", "line"}]) of a tutorial script."""
    lines = source.splitlines()
    intro, start = "", 0
    tree = ast.parse(source)
    first = tree.body[0] if tree.body else None
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        intro = first.value.value.strip()
        start = first.end_lineno
    cells, current = [], {"markdown": [], "code": [], "line": start + 1}
    in_text = False
    for number, line in enumerate(lines[start:], start=start + 1):
        if line.startswith("# %%"):
            cells.append(current)
            current = {"markdown": [], "code": [], "line": number + 1}
            in_text = True
            continue
        if in_text and (line.startswith("# ") or line == "#"):
            current["markdown"].append(line[2:])
            current["line"] = number + 1
            continue
        in_text = False
        current["code"].append(line)
    cells.append(current)
    out = []
    for cell in cells:
        code = "\n".join(cell["code"])
        stripped = code.strip("\n")
        leading = len(code) - len(code.lstrip("\n"))
        markdown = "\n".join(cell["markdown"]).strip()
        if stripped.strip() or markdown:
            out.append({"markdown": markdown, "code": stripped, "line": cell["line"] + leading})
    return intro, out


def execute(script: Path, outdir: Path) -> None:
    """Run ``script`` cell by cell in ``outdir`` (its working directory) and write ``_cells.json``."""
    import matplotlib

    matplotlib.use("Agg")
    intro, cells = split_cells(script.read_text())
    outdir.mkdir(parents=True, exist_ok=True)
    os.chdir(outdir)
    sys.path.insert(0, str(script.parent))
    namespace = {"__name__": "__main__", "__file__": str(script)}
    seen = {}
    records = []
    for cell in cells:
        buffer = io.StringIO()
        started = time.perf_counter()
        if cell["code"].strip():
            code = compile("\n" * (cell["line"] - 1) + cell["code"], str(script), "exec")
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
        records.append({**cell, "stdout": buffer.getvalue(), "files": written,
                        "seconds": time.perf_counter() - started})
    (outdir / CELLS_FILE).write_text(json.dumps({"intro": intro, "cells": records}))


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
    from mkdocs.structure.files import File

    global _workdir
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


LINK = re.compile(r"(\]\()([^)\s#][^)\s]*)(\))")


def _rebase(markdown: str, page) -> str:
    """Relative links in a script's text are written from docs/tutorials/; rebase them onto ``page``."""

    def rebase(match):
        target = match.group(2)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("/"):
            return match.group(0)
        path, _, anchor = target.partition("#")
        uri = posixpath.normpath(posixpath.join("tutorials", path))
        return f"{match.group(1)}{_relative(uri, page)}{'#' + anchor if anchor else ''}{match.group(3)}"

    return LINK.sub(rebase, markdown)


def _render_tutorial(name: str, page) -> str:
    record = _runs[name]
    parts = []
    if record["intro"]:
        parts.append(_rebase(record["intro"], page))
    script_uri = f"tutorials/{name}.py"
    parts.append(f'!!! note "Run it yourself"\n    [`docs/tutorials/{name}.py`]({_relative(script_uri, page)}) '
                 f"is a plain script: `python docs/tutorials/{name}.py` writes the figures below into the "
                 f"current folder. It ran while this page was built, in {record['seconds']:.0f} s.")
    for cell in record["cells"]:
        if cell["markdown"]:
            parts.append(_rebase(cell["markdown"], page))
        if cell["code"].strip():
            parts.append(_fence(cell["code"], "python"))
        if cell["stdout"].strip():
            parts.append(_fence(cell["stdout"], "text"))
        for file in cell["files"]:
            if file.endswith((".png", ".gif")):
                parts.append(f"![{Path(file).stem}]({_relative(record['paths'][file], page)})")
    return "\n\n".join(parts)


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

    def expand(match):
        kind, name, extra = match.group(1), match.group(2), match.group(3)
        if kind == "results":
            return _render_results(name.strip("/"), page)
        if name not in _runs:
            raise PluginError(f"{page.file.src_uri}: no tutorial docs/tutorials/{name}.py")
        if kind == "tutorial":
            return _render_tutorial(name, page)
        path = Path(_workdir.name) / name / (extra or "")
        if not extra or not path.is_file():
            raise PluginError(f"{page.file.src_uri}: tutorial {name} wrote no file {extra!r}")
        return path.read_text()

    return DIRECTIVE.sub(expand, markdown)


if __name__ == "__main__":
    execute(Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve())
