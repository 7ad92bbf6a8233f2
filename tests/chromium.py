"""Test tooling: drive a headless Chromium over the DevTools protocol (stdlib only) to check
report pages.

Chromium is started with ``--remote-debugging-pipe``: commands go in on fd 3 and replies and
events come out on fd 4, NUL-terminated JSON, so no WebSocket client is needed. Used by the
browser test (console errors, rendered plots, table rows, load time) and to take the
screenshot in ``docs/``.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-default-apps",
    "--mute-audio",
    "--hide-scrollbars",
)

#: JS run after the page's plots have rendered: what the checks look at.
PROBE_JS = """(() => {
  const tables = {};
  document.querySelectorAll("table.summary").forEach(t => {
    tables[t.getAttribute("data-suite")] = Array.from(t.tBodies[0].rows).map(
      r => r.getAttribute("data-solver"));
  });
  return JSON.stringify({
    title: document.title,
    plotDivs: document.querySelectorAll("div.plot").length,
    plotlyPlots: document.querySelectorAll("div.plot.js-plotly-plot").length,
    mainSvgs: document.querySelectorAll("div.plot .main-svg").length,
    traces: document.querySelectorAll("div.plot g.trace").length,
    rendered: document.body.getAttribute("data-plots-rendered"),
    summaryTables: tables,
    links: Array.from(document.querySelectorAll("a[href^='pages/']"))
      .map(a => a.getAttribute("href")),
    height: document.documentElement.scrollHeight,
  });
})()"""


def find_chromium() -> str | None:
    env = os.environ.get("CHROMIUM")
    if env and shutil.which(env):
        return shutil.which(env)
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@dataclass
class PageResult:
    url: str
    load_s: float
    probe: dict
    console: list[str] = field(default_factory=list)  # error-level console / log / exceptions
    messages: list[str] = field(default_factory=list)  # every console message

    @property
    def errors(self) -> list[str]:
        return self.console


class Browser:
    """A headless Chromium with one page, controlled over the DevTools pipe."""

    def __init__(self, executable: str | None = None, width: int = 1400, height: int = 1000):
        exe = executable or find_chromium()
        if exe is None:
            raise FileNotFoundError("no chromium executable found")
        self.profile = tempfile.mkdtemp(prefix="toknet-chromium-")
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        # move the child's ends above fd 100 so dup2 onto 3/4 cannot clobber them
        hi_r = fcntl.fcntl(to_child_r, fcntl.F_DUPFD, 100)
        hi_w = fcntl.fcntl(from_child_w, fcntl.F_DUPFD, 100)
        os.close(to_child_r)
        os.close(from_child_w)

        def _child() -> None:  # runs in the child before exec
            os.dup2(hi_r, 3)
            os.dup2(hi_w, 4)

        self.proc = subprocess.Popen(
            [
                exe,
                *FLAGS,
                f"--user-data-dir={self.profile}",
                f"--window-size={width},{height}",
                "--remote-debugging-pipe",
                "about:blank",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            pass_fds=(3, 4),
            preexec_fn=_child,  # noqa: PLW1509 - single-threaded test helper
        )
        os.close(hi_r)
        os.close(hi_w)
        self._out = to_child_w
        self._in = from_child_r
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []
        self.width, self.height = width, height
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"
        ]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable", session=True)
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            session=True,
        )

    # -- protocol ------------------------------------------------------------------------------
    def _send(self, msg: dict) -> None:
        data = json.dumps(msg).encode() + b"\0"
        while data:
            n = os.write(self._out, data)
            data = data[n:]

    def _recv(self, timeout: float) -> dict | None:
        deadline = time.monotonic() + timeout
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self._in], [], [], left)
            if not ready:
                return None
            chunk = os.read(self._in, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def call(
        self, method: str, params: dict | None = None, session: bool = False, timeout: float = 30.0
    ) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = self.session
        self._send(msg)
        deadline = time.monotonic() + timeout
        while True:
            reply = self._recv(max(0.0, deadline - time.monotonic()))
            if reply is None:
                raise TimeoutError(f"no reply to {method} within {timeout} s")
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str, timeout: float) -> dict | None:
        for i, ev in enumerate(self.events):
            if ev.get("method") == method:
                return self.events.pop(i)
        deadline = time.monotonic() + timeout
        while True:
            ev = self._recv(max(0.0, deadline - time.monotonic()))
            if ev is None:
                return None
            if ev.get("method") == method:
                return ev
            self.events.append(ev)

    def evaluate(self, expression: str):
        res = self.call(
            "Runtime.evaluate", {"expression": expression, "returnByValue": True}, session=True
        )
        if "exceptionDetails" in res:
            raise RuntimeError(f"evaluate failed: {res['exceptionDetails']}")
        return res.get("result", {}).get("value")

    # -- pages ---------------------------------------------------------------------------------
    def load(self, path: Path | str, timeout: float = 20.0) -> PageResult:
        """Open a page, wait until its plots rendered; console errors and wall load time.

        ``load_s`` runs from the navigation command to the page's ``data-plots-rendered``
        marker (set by report.js when every figure drew), polled every 10 ms.
        """
        url = (
            Path(path).resolve().as_uri()
            if not str(path).startswith(("file:", "http"))
            else str(path)
        )
        self.events.clear()
        t0 = time.monotonic()
        self.call("Page.navigate", {"url": url}, session=True)
        self.wait_event("Page.loadEventFired", timeout)
        deadline = t0 + timeout
        while time.monotonic() < deadline:
            done = self.evaluate(
                "document.body && (document.body.getAttribute("
                "'data-plots-rendered') !== null || "
                "!document.getElementById('figures'))"
            )
            if done:
                break
            time.sleep(0.01)
        load_s = time.monotonic() - t0
        probe = json.loads(self.evaluate(PROBE_JS))
        # drain pending events (late console messages)
        while (ev := self._recv(0.2)) is not None:
            self.events.append(ev)
        errors, messages = [], []
        for ev in self.events:
            m, p = ev.get("method"), ev.get("params", {})
            if m == "Runtime.consoleAPICalled":
                text = " ".join(
                    str(a.get("value", a.get("description", ""))) for a in p.get("args", [])
                )
                messages.append(f"{p.get('type')}: {text}")
                if p.get("type") in ("error", "assert"):
                    errors.append(f"console.{p.get('type')}: {text}")
            elif m == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                desc = d.get("exception", {}).get("description") or d.get("text", "")
                errors.append(f"uncaught: {desc}")
            elif m == "Log.entryAdded":
                e = p.get("entry", {})
                messages.append(f"log.{e.get('level')}: {e.get('text')} {e.get('url', '')}")
                if e.get("level") == "error":
                    errors.append(f"log.error: {e.get('text')} {e.get('url', '')}".strip())
        return PageResult(url, load_s, probe, errors, messages)

    def screenshot(self, out: Path | str, full_page: bool = True) -> Path:
        params: dict = {"format": "png"}
        if full_page:
            h = int(self.evaluate("document.documentElement.scrollHeight"))
            params.update(
                captureBeyondViewport=True,
                clip={"x": 0, "y": 0, "width": self.width, "height": h, "scale": 1},
            )
        data = self.call("Page.captureScreenshot", params, session=True)["data"]
        out = Path(out)
        out.write_bytes(base64.b64decode(data))
        return out

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=5)
        except Exception:  # noqa: BLE001
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._out, self._in):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.proc.stderr:
            self.proc.stderr.close()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
