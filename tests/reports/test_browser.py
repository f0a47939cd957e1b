"""The report in a real browser (headless Chromium): every figure decodes and is displayed, no script error,
nothing fetched from outside the file; and the browser check itself catches each of those faults."""

import base64
import json
import re
import shutil
import struct
import sys
import time
import zlib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.paper.registry import EXPERIMENTS

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from browser import NO_CHROMIUM, check_page, find_chromium, inside, png_size

pytestmark = [pytest.mark.skipif(find_chromium() is None, reason=NO_CHROMIUM), pytest.mark.integration]

REPO = Path(__file__).resolve().parents[2]
# Committed results with their replay data: `report` re-renders every table and figure from them, simulating
# nothing (about 15 s on two busy cores, against minutes for a tiny reproduction).
COMMITTED = {"crossing": REPO / "results" / "crossing", "thrown-box": REPO / "results" / "thrown-box" / "white"}
FIGURES = 6  # each experiment: one PNG, two GIFs
STILLS = 2  # the PNGs, embedded; the GIFs are referenced beside the report


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    """report.html re-rendered from a copy of committed results, GIFs at the tiny preset's frame count."""
    out = tmp_path_factory.mktemp("report")
    for name, folder in COMMITTED.items():
        (out / name).mkdir()
        for f in [folder / "results.jsonl", *folder.glob("replay*.npz")]:
            shutil.copy(f, out / name / f.name)
    manifest = {"experiments": {name: {"render": EXPERIMENTS[name].presets["tiny"].render} for name in COMMITTED}}
    (out / "reproduction.json").write_text(json.dumps(manifest))
    res = CliRunner().invoke(app, ["report", str(out)])
    assert res.exit_code == 0, res.output
    return out / "report.html"


def test_the_report_shows_every_figure_without_errors_or_outside_requests(report, tmp_path):
    page = report.read_text()
    assert page.count("<img ") == FIGURES and page.count('src="data:image/png;base64,') == STILLS, \
        "a figure was not rendered: are the replay data still committed beside the results?"
    animations = re.findall(r'<img alt="[^"]*" src="([^"]+\.gif)">', page)
    assert len(animations) == FIGURES - STILLS and all((report.parent / a).is_file() for a in animations)
    # the page itself and the animations beside it, then only data: URIs: nothing from outside
    local = {report.resolve().as_uri(), *((report.parent / a).resolve().as_uri() for a in animations)}
    started = time.perf_counter()
    verdict = check_page(report, allow=sorted(local - {report.resolve().as_uri()}), screenshot=tmp_path / "report.png",
                         width=1280, height=4000)
    seconds = time.perf_counter() - started
    assert verdict.ok, "\n".join(verdict.problems)
    assert len(verdict.images) == FIGURES
    for img in verdict.images:  # matplotlib figures are opaque: a truncated one leaves transparent rows
        assert img["width"] >= 100 and img["height"] >= 100, img
        if img["src"].startswith("data:"):
            assert img["painted"] == 1.0, img
        else:  # a file beside the page: loaded whole (its pixels cannot be read back from a file: URI)
            assert img["complete"] and img["natural_width"] >= 100 and img["natural_height"] >= 100, img
    assert verdict.requests[0] == report.resolve().as_uri() and set(verdict.requests) == local
    png = tmp_path / "report.png"
    assert png_size(png) == (1280, 4000)
    print(f"\nchecked in {seconds:.1f} s; screenshot {png}: {png.stat().st_size / 1e3:.0f} kB")


# ------------------------------------------------------------------ the check catches each fault
def _png(width: int = 4, height: int = 3, idat: bytes | None = None, level: int = 9) -> bytes:
    """An opaque red RGB PNG, by hand, compressed at ``level``; ``idat`` replaces its compressed pixels
    (checksums stay valid)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    rows = b"".join(b"\x00" + b"\xff\x00\x00" * width for _ in range(height))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows, level) if idat is None else idat) + chunk(b"IEND", b""))


def _data_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode()


GOOD = _data_uri(_png())
CORRUPT = _data_uri(_png(idat=b"x\x9c not a deflate stream"))  # its header intact: it loads, with its size
BODIES = {  # name: (<body> of a page, a problem the check must report)
    "broken image": ('<img src="data:image/png;base64,AAAA">', "does not load"),
    "corrupt image, intact header": (f'<img src="{CORRUPT}">', "nothing but transparent pixels"),
    "hidden image": (f'<img src="{GOOD}" style="display:none">', "is not displayed: its box is 0 x 0 px"),
    "console.error": ("<script>console.error('boom', 3)</script>", "console error: boom 3"),
    "console.warn": ("<script>console.warn('careful')</script>", "console warning: careful"),
    "uncaught exception": ("<p>x</p>\n<script>undefinedFunction()</script>",  # its line in the page itself
                           "/page.html:5)"),
    "late exception": ("<script>setTimeout(() => { throw new Error('later') }, 300)</script>", "Error: later"),
    "unhandled rejection": ("<script>Promise.reject('nope')</script>", 'Uncaught (in promise) "nope"'),
    "outside image": ('<img src="https://example.com/x.png">',
                      "requested from outside the page: https://example.com/x.png"),
    "outside stylesheet image": ('<div style="background: url(https://example.com/bg.png)">x</div>',
                                 "requested from outside the page: https://example.com/bg.png"),
    "outside script fetch": ("<script>fetch('https://example.com/api').catch(() => {})</script>",
                             "requested from outside the page: https://example.com/api"),
}


def _page(tmp_path: Path, body: str, name: str = "page.html") -> Path:
    path = tmp_path / name
    path.write_text(f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>t</title></head>\n'
                    f'<body>\n{body}\n</body></html>\n')
    return path


def test_a_clean_page_passes_and_its_image_is_measured(tmp_path):
    verdict = check_page(_page(tmp_path, f'<p>caf\u00e9</p><img src="{GOOD}" width="40">'))
    assert verdict.ok, verdict.problems
    (img,) = verdict.images
    measured = (img["natural_width"], img["natural_height"], img["width"], img["height"], img["painted"])
    assert measured == (4, 3, 40, 30, 1)


@pytest.mark.parametrize("name", BODIES)
def test_the_check_reports_the_fault(tmp_path, name):
    body, problem = BODIES[name]
    verdict = check_page(_page(tmp_path, body))
    assert any(problem in p for p in verdict.problems), verdict.problems


def test_a_truncated_image_is_only_partly_painted(tmp_path):
    """Its header is intact, so it loads, has its size and decodes: only drawing it shows the missing rows
    (why the report's test asks every figure to paint all its pixels)."""
    png = _png(20, 20, level=0)  # stored, not deflated: the first half of the data is the first half of the rows
    verdict = check_page(_page(tmp_path, f'<img src="{_data_uri(png[:len(png) // 2])}">'))
    (img,) = verdict.images
    assert img["complete"] and img["natural_width"] == 20 and 0.3 < img["painted"] < 0.6, img


def test_a_site_may_fetch_its_own_files_when_allowed(tmp_path):
    site = tmp_path / "site"
    (site / "css").mkdir(parents=True)
    (site / "css" / "site.css").write_text("p { color: #333 }\n")
    (site / "logo.png").write_bytes(_png())
    page = _page(site, '<link rel="stylesheet" href="css/site.css"><p>x</p><img src="logo.png">', "index.html")
    assert check_page(page, allow=[inside(site)]).ok
    strict = check_page(page)
    assert sorted(strict.outside) == [(site / "css" / "site.css").as_uri(), (site / "logo.png").as_uri()]
    nearby = check_page(page, allow=[inside(site / "css")])
    assert nearby.outside == ((site / "logo.png").as_uri(),)
