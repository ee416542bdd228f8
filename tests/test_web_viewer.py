"""Rerun's web viewer (quadsim.simulation.web_viewer): a recording or a live run served to a browser, on 127.0.0.1
unless told otherwise, and seen in a real headless browser.

The browser tests drive Debian's Chromium (``apt-get install chromium``) through Playwright (pip ``playwright``,
never its own browser download) and read the viewer's UI, which Rerun draws into a canvas, from a screenshot with
Tesseract OCR (``apt-get install tesseract-ocr``): the recording is on screen when the screenshot shows its
application id in the viewer's sources panel and what the recording's own views and series are named (the view
"faults: true vs estimated" of its blueprint, the series "... measured" and "rotor i thrust"). Every request the
page makes to another host is refused, so the test needs no network. The page is read once it has settled (two
screenshots a second apart are equal). With ``QUADSIM_SCREENSHOT_DIR`` set, the screenshot of the recording is
copied there (``make docs`` puts it into the documentation).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import quadsim  # noqa: F401  registers QuadFault-v0
from quadsim.simulation import SimulationConfig, simulate
from quadsim.simulation.recording import RecordingFileError, save_rrd
from quadsim.simulation.web_viewer import WebViewer, serve_web_viewer

#: Names in a quadsim recording that its views show: a view's title (the blueprint of quadsim.simulation.recording)
#: and its series' names (OCR text, lower case).
SHOWN = ("true vs estimated", "measured", "thrust")


@pytest.fixture(autouse=True)
def rerun_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    rollout = simulate(SimulationConfig(duration=2.0), lambda t: np.array([1.0, 0.0, 0.0, 0.5]))
    return save_rrd(rollout, tmp_path_factory.mktemp("rrd") / "flight.rrd")


def _accepts(address: str, port: int) -> bool:
    try:
        with socket.create_connection((address, port), timeout=1.0):
            return True
    except OSError:
        return False


def test_serves_on_loopback_only_unless_told(recording):
    with serve_web_viewer(recording, web_port=0, grpc_port=0) as viewer:
        assert viewer.host == "127.0.0.1" and viewer.local_only
        assert viewer.url.startswith(f"http://127.0.0.1:{viewer.web_port}/?url=")
        assert "127.0.0.1 only" in viewer.banner() and "--host 0.0.0.0" in viewer.banner()
        for port in (viewer.web_port, viewer.grpc_port):
            assert _accepts("127.0.0.1", port)
            assert not _accepts("127.0.0.2", port)  # another address of this machine: not listened on
    assert not viewer.running() and not _accepts("127.0.0.1", viewer.web_port)  # stopped: nothing listens
    with serve_web_viewer(recording, host="0.0.0.0", web_port=0, grpc_port=0) as viewer:
        assert not viewer.local_only and "anyone who can reach this machine" in viewer.banner()
        for port in (viewer.web_port, viewer.grpc_port):
            assert _accepts("127.0.0.2", port)  # every interface, as asked


def test_a_bad_file_or_option_is_refused_before_anything_serves(recording, tmp_path):
    with pytest.raises(FileNotFoundError):
        serve_web_viewer(tmp_path / "missing.rrd")
    (tmp_path / "text.rrd").write_text("not a recording")
    with pytest.raises(RecordingFileError, match="is not a Rerun recording"):
        serve_web_viewer(tmp_path / "text.rrd")
    with pytest.raises(ValueError, match="host must be an IP address"):
        serve_web_viewer(recording, host="localhost:9090")
    with pytest.raises(ValueError, match=r"web_port must be an integer in \[0, 65535\]"):
        serve_web_viewer(recording, web_port=70000)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ValueError, match=f"grpc_port {port} on 127.0.0.1 is already in use"):
            serve_web_viewer(recording, web_port=0, grpc_port=port)


# ------------------------------------------------------------------------------------------------ in a browser


def _browser_or_skip():
    playwright = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (pip playwright)")
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("no Chromium to drive: apt-get install chromium (Playwright's own browser download is not used)")
    if shutil.which("tesseract") is None:
        pytest.skip("no OCR to read the viewer's canvas: apt-get install tesseract-ocr")
    return playwright, chromium


def _text(png: Path) -> str:
    env = dict(os.environ, OMP_THREAD_LIMIT="1")  # one thread: on two busy cores more only wait for each other
    done = subprocess.run(["tesseract", str(png), "-"], capture_output=True, text=True, timeout=300, env=env)
    return done.stdout.lower()


def _within_one_edit(a: str, b: str) -> bool:
    """Whether ``a`` becomes ``b`` by at most one substitution, insertion or deletion (Levenshtein distance <= 1)."""
    if abs(len(a) - len(b)) > 1:
        return False
    i = 0
    while i < min(len(a), len(b)) and a[i] == b[i]:
        i += 1
    return a[i + 1 :] == b[i + 1 :] or a[i + 1 :] == b[i:] or a[i:] == b[i + 1 :]


def seen(word: str, text: str) -> bool:
    """Whether OCR's ``text`` shows ``word``: exactly, or, for a word of six letters or more, within one misread
    letter (tesseract reads the canvas's small type with the odd slip: "quadsim-tive" for "quadsim-live")."""
    if word in text:
        return True
    if len(word) < 6:
        return False
    return any(
        _within_one_edit(word, text[start : start + size])
        for size in (len(word) - 1, len(word), len(word) + 1)
        for start in range(max(0, len(text) - size + 1))
    )


@pytest.mark.parametrize("when", ["banner", "Ctrl-C stops it", "wait"])
def test_a_ctrl_c_the_moment_the_banner_is_printed_still_exits_0_and_stops_the_viewer(monkeypatch, when):
    """``quadsim view --web``'s Ctrl-C may come while the banner is being printed (a caller that reads the banner
    and interrupts at once): exit status 0 and the viewer stopped, as for a Ctrl-C during the wait."""
    import quadsim.simulation.web_viewer as web_viewer

    stopped = []

    class Process:
        def wait(self):
            if when == "wait":
                raise KeyboardInterrupt
            return 0

    class Viewer:
        process = Process()

        def banner(self):
            return "banner http://127.0.0.1:1"

        def stop(self):
            stopped.append(True)

    class Terminal:
        def write(self, text):
            if when != "wait" and text.startswith(when):
                raise KeyboardInterrupt

        def flush(self):
            pass

    monkeypatch.setattr(web_viewer, "serve_web_viewer", lambda *a, **k: Viewer())
    try:
        status = web_viewer.serve_until_interrupted("f.rrd", out=Terminal())
    except KeyboardInterrupt:  # escaped: the process would die of SIGINT (status -2), not exit 0
        pytest.fail(f"a Ctrl-C during {when!r} escaped serve_until_interrupted")
    assert status == 0 and stopped == [True]


def test_seen_allows_one_misread_letter_and_no_more():
    assert seen("quadsim-live", "sources quadsim-tive blueprint") and seen("measured", "z measurd")
    assert not seen("quadsim-live", "quadsim-tibe") and not seen("quadsim-live", "quadsim")
    assert not seen("thrust", "thirst") and seen("thrust", "rotor 1 thrust")


def _not_blank(png: Path) -> bool:
    from PIL import Image

    pixels = np.asarray(Image.open(png).convert("RGB")).reshape(-1, 3)
    _, counts = np.unique(pixels, axis=0, return_counts=True)
    return counts.max() < 0.95 * len(pixels) and len(counts) > 50  # neither one colour nor a handful


def _shows(playwright, chromium: str, url: str, words: tuple[str, ...], png: Path, *, timeout: float = 300.0) -> str:
    """Open ``url`` in headless Chromium; once the page has settled (two screenshots a second apart are equal), read
    it until a screenshot shows every word of ``words`` or ``timeout`` s have passed; return the text read."""
    with playwright.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            local = ("http://127.0.0.1:", "data:", "blob:")
            page.route(
                "**/*", lambda route: route.continue_() if route.request.url.startswith(local) else route.abort()
            )
            page.goto(url)
            deadline = time.monotonic() + timeout
            previous, text = b"", ""
            while time.monotonic() < deadline:
                page.wait_for_timeout(1000)
                shot = page.screenshot()
                if shot == previous:  # settled: nothing loads or moves any more
                    png.write_bytes(shot)
                    text = _text(png)
                    if all(seen(word, text) for word in words):
                        break
                previous = shot
            return text
        finally:
            browser.close()


def test_quadsim_view_web_shows_the_recording_in_a_browser(recording, tmp_path):
    playwright, chromium = _browser_or_skip()
    command = [sys.executable, "-m", "quadsim.simulation.web_viewer", str(recording), "--port", "0", "--grpc-port", "0"]
    interruptible = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731  as in a terminal
    server = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=interruptible
    )
    try:
        banner = server.stdout.readline()
        assert banner.startswith(f"Rerun web viewer of {recording}: http://127.0.0.1:"), server.stderr.read()
        assert "127.0.0.1 only" in server.stdout.readline()
        url = banner.split(": ", 1)[1].strip()
        png = tmp_path / "rerun-web-viewer.png"
        text = _shows(playwright, chromium, url, ("quadsim", *SHOWN), png)
        assert seen("quadsim", text) and all(seen(word, text) for word in SHOWN), text
        assert _not_blank(png)
        if os.environ.get("QUADSIM_SCREENSHOT_DIR"):
            target = Path(os.environ["QUADSIM_SCREENSHOT_DIR"])
            target.mkdir(parents=True, exist_ok=True)
            shutil.copy(png, target / png.name)
        server.send_signal(signal.SIGINT)  # Ctrl-C
        assert server.wait(timeout=60) == 0
        assert not _accepts("127.0.0.1", int(url.split(":")[2].split("/")[0]))  # its rerun process has ended
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()


def test_a_live_run_served_with_web_true_shows_in_a_browser(tmp_path):
    from quadsim.envs.live_rerun import RerunLive

    playwright, chromium = _browser_or_skip()
    env = RerunLive(gym.make("quadsim:QuadFault-v0", faults="paper-1", episode_steps=30), web=True, flush_every=5)
    try:
        viewer = env.web_viewer
        assert isinstance(viewer, WebViewer) and viewer.host == "127.0.0.1" and viewer.running()
        env.reset(seed=0)
        for _ in range(20):
            env.step(env.action_space.sample())
        env.logger.flush()
        text = _shows(playwright, chromium, viewer.url, ("quadsim-live", *SHOWN), tmp_path / "live.png")
        assert seen("quadsim-live", text) and all(seen(word, text) for word in SHOWN), text
        assert _not_blank(tmp_path / "live.png")
    finally:
        env.close()
    assert not viewer.running()  # the server stops with the env
