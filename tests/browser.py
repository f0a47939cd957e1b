"""A page as a reader's browser shows it: headless Chromium driven over its DevTools protocol on a pipe.

``check_page(path, allow=(), screenshot=None) -> PageVerdict`` opens ``file://path`` in one headless
Chromium (``--remote-debugging-pipe``: NUL-separated JSON messages on file descriptors 3 and 4, so no
DevTools client and no pip dependency), in a 1280 x 4000 px viewport, with the network blocked
(``--host-resolver-rules``: an outside URL fails to load, and is still seen). It collects what the
browser itself reports, not what a script injected into the page could observe:

- every request (``Network.requestWillBeSent``, ``file://`` ones included; ``data:`` URIs are always
  allowed, the page's own URL and the prefixes in ``allow`` too, e.g. ``[inside(site)]``) and every load
  that failed (``Network.loadingFailed``);
- ``console.error``/``warn``/``assert`` calls (``Runtime.consoleAPICalled``), the browser's own error and
  warning messages (``Log.entryAdded``: CORS, blocked local files...), uncaught exceptions and unhandled
  rejections (``Runtime.exceptionThrown``);
- after ``load`` and one second of the page's timers (virtual time: no real wait), each ``<img>``:
  loaded (``complete``, ``naturalWidth > 0``), decoded (``img.decode()``), drawn (``painted``: the share of
  its pixels that are not fully transparent once drawn onto a canvas, 1.0 for an opaque figure, None when the
  canvas may not be read, e.g. a ``file://`` image; a corrupt or truncated PNG whose header is intact loads,
  has its size, and paints little or nothing) and displayed (a non-zero layout box).

``screenshot``: a PNG of that viewport, taken in the same run. A lazy image outside the viewport counts as
not loaded.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import os
import queue
import shutil
import signal
import struct
import subprocess
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Self

__all__ = ["NO_CHROMIUM", "PageVerdict", "check_page", "find_chromium", "inside", "png_size"]

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
NO_CHROMIUM = ("no chromium binary on PATH (tried " + ", ".join(CANDIDATES) + "); CI installs Debian's "
               "chromium in .ci/run; here: apt-get install chromium")
# --no-sandbox: CI runs as root. The resolver rule blocks the network: nothing leaves the machine.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
         "--no-default-browser-check", "--disable-background-networking", "--disable-extensions",
         "--disable-component-update", "--disable-sync", "--hide-scrollbars", "--mute-audio",
         "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1", "--remote-debugging-pipe")
SETTLE_MS = 1000  # the page's timers after `load`, in virtual time
CONSOLE_TYPES = ("error", "warning", "assert")  # of Runtime.consoleAPICalled: console.error, .warn, .assert

IMAGES = """(async () => {
  const painted = (img) => {
    const canvas = document.createElement("canvas");
    canvas.width = img.naturalWidth; canvas.height = img.naturalHeight;
    const ctx = canvas.getContext("2d");
    ctx.drawImage(img, 0, 0);
    let data;
    try { data = ctx.getImageData(0, 0, canvas.width, canvas.height).data; } catch (e) { return null; }
    let n = 0;
    for (let i = 3; i < data.length; i += 4) if (data[i] !== 0) n++;
    return n / (data.length / 4);
  };
  const out = [];
  for (const img of document.images) {
    const box = img.getBoundingClientRect();
    const item = {src: (img.currentSrc || img.src).slice(0, 80), complete: img.complete,
                  natural_width: img.naturalWidth, natural_height: img.naturalHeight,
                  width: box.width, height: box.height, decoded: false, painted: null};
    if (img.complete && img.naturalWidth > 0) {
      item.decoded = await img.decode().then(() => true, (e) => String(e));
      try { item.painted = painted(img); } catch (e) { item.painted = 0; }
    }
    out.push(item);
  }
  return out;
})()"""


@dataclasses.dataclass(frozen=True)
class PageVerdict:
    """What the page did in the browser; ``problems`` says what is wrong with it, ``ok`` that nothing is.

    images: one dict per <img> in document order: src (its first 80 characters), complete, natural_width,
      natural_height, width and height (its layout box, CSS px), decoded (True or the error), painted.
    console: "error: ..." / "warning: ..." / "assert: ..." per console call or browser message.
    errors: uncaught exceptions, unhandled rejections, loads that failed.
    requests: every URL the page requested, in order, data: URIs left out.
    outside: those of ``requests`` that are neither the page nor under a prefix in ``allow``.
    failure: why there is no verdict (the browser failed, the page never finished loading); else "".
    """

    images: tuple[dict, ...] = ()
    console: tuple[str, ...] = ()
    errors: tuple[str, ...] = ()
    requests: tuple[str, ...] = ()
    outside: tuple[str, ...] = ()
    failure: str = ""

    @property
    def problems(self) -> list[str]:
        problems = [self.failure] if self.failure else []
        for i, img in enumerate(self.images):
            name = f"image {i} ({img['src'][:50]}...)"
            if not img["complete"] or img["natural_width"] == 0:
                problems.append(f"{name} does not load")
            elif img["decoded"] is not True:
                problems.append(f"{name} does not decode: {img['decoded']}")
            elif img["painted"] == 0:
                problems.append(f"{name} decodes to nothing but transparent pixels (corrupt data?)")
            if img["width"] == 0 or img["height"] == 0:
                problems.append(f"{name} is not displayed: its box is {img['width']} x {img['height']} px")
        problems += [f"console {c}" for c in self.console]
        problems += self.errors
        problems += [f"requested from outside the page: {url}" for url in self.outside]
        return problems

    @property
    def ok(self) -> bool:
        return not self.problems


def find_chromium() -> str | None:
    """The first Chromium-like browser on PATH, or None."""
    return next((found for found in map(shutil.which, CANDIDATES) if found), None)


def inside(folder: str | Path) -> str:
    """The URL prefix of the files under ``folder``: ``check_page(site / "index.html", allow=[inside(site)])``."""
    return Path(folder).resolve().as_uri().rstrip("/") + "/"


def png_size(png: str | Path) -> tuple[int, int]:
    """(width, height) from a PNG's header; ValueError when it is not a PNG."""
    head = Path(png).read_bytes()[:24]
    if head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise ValueError(f"{png} is not a PNG")
    return struct.unpack(">II", head[16:24])


class _Chromium:
    """One headless Chromium with a fresh profile, spoken to over the DevTools pipe; killed on exit."""

    def __init__(self, deadline: float):
        binary = find_chromium()
        if binary is None:
            raise FileNotFoundError(NO_CHROMIUM)
        self.deadline, self.events, self.next_id = deadline, [], 0
        self.messages: queue.Queue = queue.Queue()
        self.profile = tempfile.TemporaryDirectory(prefix="chromium-profile-")
        self.stderr = open(Path(self.profile.name) / "stderr.txt", "w+")  # noqa: SIM115  (closed in __exit__)
        to_browser, self.commands = os.pipe()
        self.replies, from_browser = os.pipe()
        # The browser reads fd 3 and writes fd 4: the pipe ends go in as stdin and stdout (whatever their
        # numbers here), and the shell moves them there.
        self.proc = subprocess.Popen(
            ["sh", "-c", 'exec "$0" "$@" 3<&0 4>&1 </dev/null >/dev/null', binary, *FLAGS,
             f"--user-data-dir={self.profile.name}", "about:blank"],
            stdin=to_browser, stdout=from_browser, stderr=self.stderr, start_new_session=True)
        os.close(to_browser)
        os.close(from_browser)
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        pending = b""
        while chunk := os.read(self.replies, 1 << 16):
            *complete, pending = (pending + chunk).split(b"\0")
            for message in complete:
                self.messages.put(json.loads(message))
        self.messages.put(None)  # the browser closed the pipe

    def _next(self) -> dict:
        try:
            message = self.messages.get(timeout=max(0.0, self.deadline - time.monotonic()))
        except queue.Empty:
            raise TimeoutError("the browser did not answer in time") from None
        if message is None:
            raise RuntimeError("the browser exited")
        if message.get("method") == "Inspector.targetCrashed":
            raise RuntimeError("the page crashed")
        return message

    def send(self, method: str, session: str | None = None, **params) -> dict:
        """The result of ``method``; events that arrive meanwhile are kept in ``events``."""
        self.next_id += 1
        message = {"id": self.next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self.commands, json.dumps(message).encode() + b"\0")
        while (reply := self._next()).get("id") != self.next_id:
            self.events.append(reply)
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error'].get('message')}")
        return reply["result"]

    def wait(self, method: str, since: int = 0) -> dict:
        """The first event ``method`` from ``events[since]`` on (already kept, or the next to arrive)."""
        for event in self.events[since:]:
            if event.get("method") == method:
                return event
        while (event := self._next()).get("method") != method:
            self.events.append(event)
        self.events.append(event)
        return event

    def log_tail(self) -> str:
        self.stderr.seek(0)
        return "\n".join(line for line in self.stderr.read().splitlines() if "dbus" not in line)[-1500:]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        try:
            os.write(self.commands, json.dumps({"id": 0, "method": "Browser.close"}).encode() + b"\0")
            self.proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            pass
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.reader.join(timeout=5)  # it sees the end of the pipe, then its descriptor may go
        os.close(self.commands)
        os.close(self.replies)
        self.stderr.close()
        self.profile.cleanup()


def _exception(details: dict) -> str:
    thrown = details.get("exception", {})
    what = (thrown.get("description") or json.dumps(thrown.get("value"))).splitlines()[0]
    return f"{details['text']} {what} ({details.get('url', '')}:{details.get('lineNumber', -1) + 1})"


def _argument(arg: dict) -> str:
    return str(arg["value"]) if "value" in arg else arg.get("description", arg["type"])


def check_page(path: str | Path, allow: Sequence[str] = (), screenshot: str | Path | None = None,
               width: int = 1280, height: int = 4000, timeout: float = 60.0) -> PageVerdict:
    """Open ``path`` (a file, or an http:// URL such as a site served on the loopback) in headless Chromium and
    report what a reader would meet (see the module docstring).

    allow: URL prefixes the page may request besides data: URIs and itself, e.g. ``[inside(site)]``.
    screenshot: where to write a PNG of the ``width`` x ``height`` viewport once the page has settled.
    timeout: seconds for the whole check, browser start included.
    """
    url = path if isinstance(path, str) and path.startswith(("http://", "https://")) else Path(path).resolve().as_uri()
    with _Chromium(time.monotonic() + timeout) as browser:
        try:
            target = browser.send("Target.createTarget", url="about:blank")["targetId"]
            session = browser.send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            for domain in ("Page", "Runtime", "Log", "Network"):
                browser.send(f"{domain}.enable", session)
            browser.send("Emulation.setDeviceMetricsOverride", session, width=width, height=height,
                         deviceScaleFactor=1, mobile=False)
            start = len(browser.events)  # about:blank's events are not the page's
            navigated = browser.send("Page.navigate", session, url=url)
            if "errorText" in navigated:
                return PageVerdict(failure=f"{url} did not open: {navigated['errorText']}")
            browser.wait("Page.loadEventFired", since=start)
            browser.send("Emulation.setVirtualTimePolicy", session, policy="advance", budget=SETTLE_MS)
            browser.wait("Emulation.virtualTimeBudgetExpired")
            images = browser.send("Runtime.evaluate", session, expression=IMAGES, awaitPromise=True,
                                  returnByValue=True)["result"]["value"]
            if screenshot is not None:
                png = browser.send("Page.captureScreenshot", session, format="png")["data"]
                Path(screenshot).write_bytes(base64.b64decode(png))
        except (TimeoutError, RuntimeError, OSError) as e:  # OSError: the pipe broke
            return PageVerdict(failure=f"{url}: {e}\n{browser.log_tail()}")
        events = browser.events[start:]

    requests, console, errors = [], [], []
    urls = {}  # requestId -> URL
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Network.requestWillBeSent" and not params["request"]["url"].startswith("data:"):
            urls[params["requestId"]] = params["request"]["url"]
            requests.append(params["request"]["url"])
        elif method == "Network.loadingFailed" and params["requestId"] in urls:
            errors.append(f"failed to load {urls[params['requestId']]}: {params['errorText']}")
        elif method == "Runtime.consoleAPICalled" and params["type"] in CONSOLE_TYPES:
            console.append(f"{params['type']}: " + " ".join(map(_argument, params["args"])))
        elif method == "Log.entryAdded" and params["entry"]["level"] in ("error", "warning") \
                and "networkRequestId" not in params["entry"]:  # failed loads: already in errors
            entry = params["entry"]
            console.append(f"{entry['level']}: {entry['text']}" + (f" ({entry['url']})" if entry.get("url") else ""))
        elif method == "Runtime.exceptionThrown":
            errors.append(_exception(params["exceptionDetails"]))
    return PageVerdict(
        images=tuple(images), console=tuple(console), errors=tuple(errors), requests=tuple(requests),
        outside=tuple(u for u in requests if u != url and not any(u.startswith(a) for a in allow)))
