"""A replay as a file or a service: the HTML page, a PNG screenshot by headless Chromium, the live viewer.

- ``write_html(solution, path)``: the animated scene as one self-contained HTML page (three.js and the
  scene inlined; it works offline), written atomically;
- ``screenshot(html, png)``: that page rendered by headless Chromium (WebGL in software, SwiftShader);
- ``serve(solution)``: the live viewer on 127.0.0.1 until Ctrl-C, SIGTERM or a duration (``pinsts
  replay`` without ``--html``).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time as _time

from ..atomic import write_text
from ..checks import check_writable
from ..errors import PinstsError
from ..solution import Solution
from .curves import html_panel
from .replay import Replay

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
)


def write_html(
    solution: Solution | str | os.PathLike,
    path: str | os.PathLike,
    loop: bool = True,
    human_meshes: bool = False,
    curves: bool = True,
) -> str:
    """Write the animated scene of ``solution`` to ``path`` as a self-contained HTML page, atomically
    (temporary file in the same folder, then rename); ``human_meshes``: the human with
    ``human_description``'s meshes (``Replay``); ``curves``: below the scene (one screen high), the
    solution's curves as an inlined PNG (``curves.html_panel``). Returns the path."""
    path = check_writable(path)
    with Replay(solution, port=0, human_meshes=human_meshes) as replay:
        text = replay.html(loop)
        if curves:
            text = with_panel(text, html_panel(replay.solution))
    write_text(path, text)
    return path


def with_panel(page: str, panel: str) -> str:
    """``page`` (meshcat's static page) with ``panel`` after the viewer, before the body's end."""
    end = page.rfind("</body>")
    if end < 0:
        raise PinstsError("the replay page has no </body> to put the curves before")
    return page[:end] + panel + "\n" + page[end:]


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable, or None."""
    for name in CHROMIUM_NAMES:
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def screenshot(
    html: str | os.PathLike,
    png: str | os.PathLike,
    width: int = 1280,
    height: int = 720,
    wait_ms: int = 1000,
    timeout: float = 120.0,
) -> str:
    """Render ``html`` in headless Chromium (WebGL in software, SwiftShader) and save a PNG screenshot
    ``width`` x ``height`` pixels. Returns the PNG's absolute path.

    The page runs for ``wait_ms`` ms of virtual time first (the scene loads, then the animation plays:
    it holds the first pose ``HOLD_START`` s, so 1 ms to ~400 ms shows the start). Raises ``PinstsError``
    if Chromium is missing, fails or takes longer than ``timeout`` s.
    """
    exe = find_chromium()
    if exe is None:
        raise PinstsError("no chromium found (Debian: apt-get install chromium)")
    html, png = os.path.abspath(html), os.path.abspath(png)
    profile = tempfile.mkdtemp(prefix="pinsts-chromium-")
    # --virtual-time-budget hangs with --disable-gpu (docs/design.md, Pitfalls): leave that flag out here
    flags = [f for f in CHROMIUM_FLAGS if f != "--disable-gpu"]
    cmd = [
        exe,
        *flags,
        f"--user-data-dir={profile}",
        f"--window-size={width},{height}",
        f"--virtual-time-budget={max(1, int(wait_ms))}",
        f"--screenshot={png}",
        "file://" + html,
    ]
    # its own process group, so that a timeout ends the browser's helper processes too
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise PinstsError(f"chromium did not finish the screenshot within {timeout:g} s") from None
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    if proc.returncode != 0 or not os.path.isfile(png):
        last = (stderr.strip().splitlines() or ["no output"])[-1]
        raise PinstsError(f"chromium failed (exit {proc.returncode}): {last}")
    return png


def serve(
    solution: Solution | str | os.PathLike,
    port: int | None = None,
    duration: float | None = None,
    loop: bool = True,
    announce=print,
    human_meshes: bool = False,
) -> dict:
    """Open the live viewer on 127.0.0.1 (``port`` as ``Replay``'s), announce its URL, and keep serving
    the animation (looping if ``loop``; ``human_meshes`` as ``write_html``'s) until Ctrl-C (SIGINT),
    SIGTERM or ``duration`` seconds.
    Returns a summary: ``url``, ``frames``, ``duration_s`` (the motion's, [s])."""

    def stop(signum, frame):
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, stop) if main_thread else None
    try:
        with Replay(solution, port=port, human_meshes=human_meshes) as replay:
            replay.animate(loop)
            announce(f"meshcat viewer: {replay.url}  (Ctrl-C to quit)")
            start = _time.perf_counter()
            try:
                while duration is None or _time.perf_counter() - start < duration:
                    _time.sleep(0.1)
            except KeyboardInterrupt:
                pass
            return {"url": replay.url, "frames": replay.n_frames, "duration_s": float(replay.time[-1])}
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
