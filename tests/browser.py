"""Load an HTML file in headless chromium and check it as a reader's browser shows it.

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
JSON messages ending in a NUL byte, commands on the browser's fd 3, replies and events on its
fd 4), with the standard library only. :func:`check_page` opens the page at a given window
width and returns what a test asserts on: the images that failed to decode, the console
errors (console calls, uncaught exceptions, and the browser's own log errors such as a
resource that failed to load) and the elements that stick out of the page's column, with
every ``<details>`` closed and then opened.

Run as a script to check a page by hand: ``python tests/browser.py RUN/report.html``.
"""

from __future__ import annotations

import fcntl
import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: Flags for a headless chromium run as root on a closed network: no sandbox (root), no
#: GPU, and none of the background connections (component updates, sync, QUIC probes) that
#: a closed network refuses and that would otherwise log errors.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--disable-extensions", "--mute-audio",
         "--hide-scrollbars")


def chromium() -> str | None:
    """The chromium executable: ``$TAPLAB_CHROMIUM``, else ``chromium`` on PATH."""
    return shutil.which(os.environ.get("TAPLAB_CHROMIUM", "chromium"))


#: What the page is checked for, evaluated in it once loaded. Overflow: an element whose box
#: reaches beyond the column of the body (its content box) or the window, unless an ancestor
#: inside the column scrolls or clips it sideways (a wide table in its own scrolling box).
CHECK_JS = r"""
(async () => {
  const bad = [];
  const images = Array.from(document.images);
  for (const img of images) {
    try { await img.decode(); } catch (e) { bad.push(img.alt || img.src.slice(0, 60)); continue; }
    if (!img.naturalWidth || !img.naturalHeight) bad.push(img.alt || img.src.slice(0, 60));
  }
  function name(el) {
    let s = el.tagName.toLowerCase();
    if (el.id) s += '#' + el.id;
    const cls = typeof el.className === 'string' ? el.className : '';
    if (cls) s += '.' + cls.split(' ').join('.');
    const t = (el.textContent || '').trim().slice(0, 40);
    return t ? s + ' "' + t + '"' : s;
  }
  function overflow() {
    const body = document.body;
    const br = body.getBoundingClientRect();
    const cs = getComputedStyle(body);
    const right = Math.min(br.right - parseFloat(cs.paddingRight),
                           document.documentElement.clientWidth);
    const left = Math.max(br.left + parseFloat(cs.paddingLeft), 0);
    // inside a box within the column that scrolls or clips sideways (from el up)?
    function isClipped(el) {
      for (let p = el; p && p !== body; p = p.parentElement) {
        const pr = p.getBoundingClientRect();
        if (getComputedStyle(p).overflowX !== 'visible' && pr.right <= right + 1
            && pr.left >= left - 1) return true;
      }
      return false;
    }
    const out = [];
    for (const el of body.querySelectorAll('*')) {
      const r = el.getBoundingClientRect();
      if ((r.width === 0 && r.height === 0) || !el.checkVisibility()) continue;
      if (r.right <= right + 1 && r.left >= left - 1) continue;
      if (isClipped(el.parentElement)) continue;
      out.push(name(el) + ' [' + Math.round(r.left) + ', ' + Math.round(r.right) + '] beyond ['
               + Math.round(left) + ', ' + Math.round(right) + ']');
    }
    // text sticking out of its own box (a long word in a <pre> or a fixed-width cell)
    const walker = document.createTreeWalker(body, NodeFilter.SHOW_TEXT);
    const range = document.createRange();
    for (let node = walker.nextNode(); node; node = walker.nextNode()) {
      if (!node.textContent.trim() || !node.parentElement.checkVisibility()) continue;
      range.selectNodeContents(node);
      const rects = Array.from(range.getClientRects());
      if (!rects.some(r => r.right > right + 1 || r.left < left - 1)) continue;
      if (!isClipped(node.parentElement)) out.push('text in ' + name(node.parentElement));
    }
    return {scroll_width: document.documentElement.scrollWidth,
            client_width: document.documentElement.clientWidth, elements: out.slice(0, 30)};
  }
  const closed = overflow();
  const details = document.querySelectorAll('details');
  details.forEach(d => { d.open = true; });
  await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
  const opened = overflow();
  return {n_images: images.length, bad_images: bad, n_details: details.length,
          closed: closed, opened: opened, title: document.title,
          height: document.documentElement.scrollHeight};
})()
"""


@dataclass
class PageCheck:
    """What :func:`check_page` found."""

    n_images: int = 0
    bad_images: list[str] = field(default_factory=list)
    console_errors: list[str] = field(default_factory=list)
    overflow_closed: list[str] = field(default_factory=list)
    overflow_opened: list[str] = field(default_factory=list)
    scroll_width: int = 0
    client_width: int = 0
    n_details: int = 0
    height: int = 0
    title: str = ""

    @property
    def overflows(self) -> bool:
        """Whether anything sticks out sideways (details closed or open)."""
        return bool(self.overflow_closed or self.overflow_opened
                    or self.scroll_width > self.client_width)


def _high(fd: int) -> int:
    """``fd`` moved to a descriptor number >= 10, closed on exec (the original closed)."""
    out = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return out


class DevTools:
    """A chromium process and its DevTools pipe."""

    def __init__(self, exe: str, profile: Path):
        to_r, self._to_w = os.pipe()    # commands: we write, chromium reads on fd 3
        self._from_r, from_w = os.pipe()  # replies: chromium writes on fd 4, we read
        # moved above fd 9 first, so that putting them on 3 and 4 cannot overwrite one with
        # the other; both close on exec, like every descriptor Python opens (PEP 446)
        to_r, from_w = (_high(fd) for fd in (to_r, from_w))

        def pipes_on_3_and_4() -> None:  # in the child, before exec: dup2 clears close-on-exec
            os.dup2(to_r, 3)
            os.dup2(from_w, 4)

        args = [exe, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-pipe",
                "about:blank"]
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, close_fds=False,
                                     preexec_fn=pipes_on_3_and_4)
        os.close(to_r)
        os.close(from_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []

    def send(self, method: str, params: dict[str, Any] | None = None,
             session: str | None = None, timeout: float = 60.0) -> dict[str, Any]:
        """Send one command and wait for its reply (events meanwhile are kept)."""
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session is not None:
            msg["sessionId"] = session
        try:
            os.write(self._to_w, json.dumps(msg).encode() + b"\0")
        except BrokenPipeError:
            raise RuntimeError(f"chromium has quit: {self.stderr()}") from None
        want = self._id
        while True:
            m = self.receive(timeout)
            if m.get("id") == want:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def receive(self, timeout: float) -> dict[str, Any]:
        """The next message from chromium."""
        deadline = time.monotonic() + timeout
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_r], [], [], left)[0]:
                raise TimeoutError("no reply from chromium")
            chunk = os.read(self._from_r, 1 << 20)
            if not chunk:
                raise RuntimeError(f"chromium closed its pipe: {self.stderr()}")
            self._buf += chunk
        raw, _, self._buf = self._buf.partition(b"\0")
        return json.loads(raw)

    def wait_event(self, method: str, session: str, timeout: float = 60.0) -> dict[str, Any]:
        """Wait for event ``method`` of ``session`` (events already received count)."""
        for e in self.events:
            if e.get("method") == method and e.get("sessionId") == session:
                return e
        deadline = time.monotonic() + timeout
        while True:
            m = self.receive(max(deadline - time.monotonic(), 0.01))
            self.events.append(m)
            if m.get("method") == method and m.get("sessionId") == session:
                return m

    def stderr(self) -> str:
        """The end of what chromium wrote on stderr, once it has quit."""
        if self.proc.poll() is None or self.proc.stderr is None:
            return "(still running)"
        return self.proc.stderr.read().decode(errors="replace")[-2000:]

    def close(self) -> None:
        """Ask the browser to quit, then make sure it has."""
        try:
            self.send("Browser.close", timeout=10)
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._to_w, self._from_r):
            os.close(fd)
        if self.proc.stderr:
            self.proc.stderr.close()


def _errors(events: list[dict[str, Any]], session: str) -> list[str]:
    out = []
    for e in events:
        if e.get("sessionId") != session:
            continue
        p = e.get("params", {})
        if e.get("method") == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append("console: " + " ".join(str(a.get("value", a.get("description", "")))
                                               for a in p.get("args", [])))
        elif e.get("method") == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            out.append("exception: " + str(d.get("text")) + " "
                       + str(d.get("exception", {}).get("description", "")))
        elif e.get("method") == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            entry = p["entry"]
            out.append(f"log ({entry.get('source')}): {entry.get('text')} {entry.get('url', '')}")
    return out


def check_page(path: str | Path, width: int = 1400, height: int = 1000,
               exe: str | None = None, timeout: float = 120.0) -> PageCheck:
    """Load ``path`` in headless chromium at ``width`` x ``height`` CSS pixels and check it.

    Raises
    ------
    FileNotFoundError
        Without a chromium executable.
    """
    exe = exe or chromium()
    if exe is None:
        raise FileNotFoundError("chromium not found (make setup installs it)")
    url = Path(path).resolve().as_uri()
    with tempfile.TemporaryDirectory(prefix="taplab-chromium-") as profile:
        dt = DevTools(exe, Path(profile))
        try:
            target = dt.send("Target.createTarget", {"url": "about:blank"}, timeout=timeout)
            session = dt.send("Target.attachToTarget", {"targetId": target["targetId"],
                                                        "flatten": True})["sessionId"]
            for method in ("Runtime.enable", "Log.enable", "Page.enable"):
                dt.send(method, session=session)
            dt.send("Emulation.setDeviceMetricsOverride",
                    {"width": width, "height": height, "deviceScaleFactor": 1,
                     "mobile": False}, session=session)
            dt.events.clear()
            dt.send("Page.navigate", {"url": url}, session=session)
            dt.wait_event("Page.loadEventFired", session, timeout)
            res = dt.send("Runtime.evaluate", {"expression": CHECK_JS, "awaitPromise": True,
                                               "returnByValue": True}, session=session,
                          timeout=timeout)
            if "exceptionDetails" in res:
                raise RuntimeError(f"the check failed in the page: {res['exceptionDetails']}")
            v = res["result"]["value"]
            return PageCheck(
                n_images=v["n_images"], bad_images=v["bad_images"],
                console_errors=_errors(dt.events, session),
                overflow_closed=v["closed"]["elements"], overflow_opened=v["opened"]["elements"],
                scroll_width=max(v["closed"]["scroll_width"], v["opened"]["scroll_width"]),
                client_width=v["closed"]["client_width"], n_details=v["n_details"],
                height=v["height"], title=v["title"])
        finally:
            dt.close()


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(arg, json.dumps(check_page(arg).__dict__, indent=1, ensure_ascii=False))
