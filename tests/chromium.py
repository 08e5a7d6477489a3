"""Headless Chromium over the DevTools protocol on a pipe (--remote-debugging-pipe): no Python library.

Chromium reads JSON commands, each ended by a NUL byte, from file descriptor 3 and writes replies and
events the same way to descriptor 4. ``load(url)`` opens a page, waits for its load event and collects
script errors, console errors and failed requests while it loads.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time


def find_chromium() -> str | None:
    """Path of Debian's ``chromium`` (or another Chromium / Chrome binary), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if shutil.which(name):
            return shutil.which(name)
    return None


class Chromium:
    """One headless browser process; use as a context manager."""

    def __init__(self, binary: str, width: int = 1280, height: int = 900, timeout_s: float = 60.0):
        self.width, self.height, self.timeout_s = width, height, timeout_s
        self.profile = tempfile.mkdtemp(prefix="radiance-chromium-")
        to_child, self._w = os.pipe()
        self._r, from_child = os.pipe()
        # bash (dash takes single-digit descriptors only) puts our pipe ends on 3 and 4, where Chromium reads.
        cmd = ["bash", "-c", f'exec "$0" "$@" 3<&{to_child} 4>&{from_child}', binary, "--headless",
               "--disable-gpu", "--no-sandbox", "--no-first-run", "--no-default-browser-check",
               "--allow-file-access-from-files", "--remote-debugging-pipe", f"--user-data-dir={self.profile}",
               f"--window-size={width},{height}", "about:blank"]
        self.log = open(os.path.join(self.profile, "chromium.log"), "w+")
        self.proc = subprocess.Popen(cmd, pass_fds=(to_child, from_child), stdin=subprocess.DEVNULL,
                                     stdout=self.log, stderr=subprocess.STDOUT)
        os.close(to_child)
        os.close(from_child)
        self._buf, self._id, self.events = b"", 0, []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        try:
            self.send("Browser.close")
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._w)
        os.close(self._r)
        self.log.close()
        shutil.rmtree(self.profile, ignore_errors=True)
        return False

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                self.log.seek(0)
                raise RuntimeError("chromium closed its DevTools pipe (it crashed or exited): "
                                   + self.log.read()[-1500:])
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method: str, session: str | None = None, **params) -> dict:
        """Send one command and return its result; events that arrive meanwhile go to ``self.events``."""
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str) -> dict:
        deadline = time.monotonic() + self.timeout_s
        for i, ev in enumerate(self.events):
            if ev.get("method") == method:
                return self.events.pop(i)
        while True:
            ev = self._read_message(deadline)
            if ev.get("method") == method:
                return ev
            self.events.append(ev)

    def load(self, url: str) -> "Page":
        """Open ``url`` in a new tab and wait for its load event."""
        target = self.send("Target.createTarget", url="about:blank")["targetId"]
        session = self.send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable", session)
        self.send("Emulation.setDeviceMetricsOverride", session, width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)
        self.events.clear()
        self.send("Page.navigate", session, url=url)
        self.wait_event("Page.loadEventFired")
        return Page(self, session)


class Page:
    """A loaded tab: evaluate JavaScript, list problems, take screenshots."""

    def __init__(self, browser: Chromium, session: str):
        self.browser, self.session = browser, session

    def evaluate(self, expression: str):
        out = self.browser.send("Runtime.evaluate", self.session, expression=expression, returnByValue=True,
                                awaitPromise=True)
        if "exceptionDetails" in out:
            raise RuntimeError(f"script failed: {out['exceptionDetails'].get('text')}")
        return out["result"].get("value")

    def images(self) -> list[dict]:
        """Every <img>: its src, whether it finished loading and its decoded width (0 = broken)."""
        return self.evaluate("Array.from(document.images).map(i => ({src: i.getAttribute('src'), "
                             "complete: i.complete, width: i.naturalWidth}))")

    def problems(self) -> list[str]:
        """Script exceptions, console errors, error log entries and failed requests seen so far."""
        self.browser.send("Runtime.evaluate", self.session, expression="0")  # flush pending events
        out = []
        for ev in self.browser.events:
            method, p = ev.get("method"), ev.get("params", {})
            if method == "Runtime.exceptionThrown":
                out.append("exception: " + p["exceptionDetails"].get("text", ""))
            elif method == "Runtime.consoleAPICalled" and p.get("type") == "error":
                out.append("console.error: " + " ".join(str(a.get("value")) for a in p.get("args", [])))
            elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append("log: " + p["entry"].get("text", "") + " " + p["entry"].get("url", ""))
            elif method == "Network.loadingFailed":
                out.append("request failed: " + p.get("errorText", ""))
        return out

    def screenshot(self, path, full_page: bool = False) -> None:
        """PNG of the first screen (what a reader sees on opening), or of the whole page."""
        params = {"format": "png"}
        if full_page:
            height = self.evaluate("document.documentElement.scrollHeight")
            params.update(captureBeyondViewport=True,
                          clip={"x": 0, "y": 0, "width": self.browser.width, "height": height, "scale": 1})
        data = self.browser.send("Page.captureScreenshot", self.session, **params)["data"]
        with open(path, "wb") as fh:
            fh.write(base64.b64decode(data))
