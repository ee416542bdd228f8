"""Rerun's web viewer served over HTTP: a recording (or a live stream) in a browser, for machines without a display.

``quadsim view FILE.rrd --web`` runs :func:`serve_until_interrupted`; ``RerunLive(env, web=True)`` serves a live
run the same way (:mod:`quadsim.envs.live_rerun`). Both start the ``rerun`` executable of the rerun-sdk wheel,
which carries the web viewer inside it (the page and its wasm are served from the binary; nothing is fetched from
the network), as ``rerun [FILE] --serve-web --bind HOST --port GRPC --web-viewer-port WEB``: an HTTP server on
``WEB`` for the viewer page and a gRPC server on ``GRPC`` from which the page reads the recording (a file is
loaded into it; a live stream is sent to it by ``rr.RecordingStream.connect_grpc``). The browser fetches both, so
both ports must be reachable from it.

Both servers listen on ``host``, ``127.0.0.1`` by default: only this machine can open the viewer. Rerun's own
defaults listen on every interface (the CLI's ``--bind`` defaults to ``0.0.0.0``, and the SDK's
``rr.serve_grpc``/``rr.serve_web_viewer`` have no bind address at all), which puts a recording on the network of
whoever runs it; :func:`serve_web_viewer` asks for every interface only when ``host`` says so (``0.0.0.0`` or
``::``). From another machine, forward both ports over SSH and open the printed URL there::

    ssh -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876 HEADLESS-HOST

Ports: ``None`` takes Rerun's default (web 9090, gRPC 9876) when it is free on ``host``, else a free port; ``0``
always a free port; any other port must be free (a :class:`ValueError` names it otherwise). The ``rerun`` process
ends with :meth:`WebViewer.stop`, at interpreter exit, and on Linux also when the process that started it dies
(``PR_SET_PDEATHSIG``, :func:`quadsim.simulation.lifetime.die_with_parent`).

Measured (rerun-sdk 0.46.1, 2-core development machine, ``ps``): while it serves a *file*, the ``rerun`` process
keeps one core busy (95-100 %) even with no browser connected; serving a live stream (``path=None``) it idles
(0.2 %). Stop the viewer when done looking.
"""

from __future__ import annotations

import argparse
import atexit
import functools
import importlib.util
import ipaddress
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO
from urllib.parse import quote

__all__ = [
    "DEFAULT_GRPC_PORT",
    "DEFAULT_HOST",
    "DEFAULT_WEB_PORT",
    "WebViewer",
    "add_arguments",
    "main",
    "serve_until_interrupted",
    "serve_web_viewer",
]

#: Where the servers listen unless told otherwise: this machine only.
DEFAULT_HOST = "127.0.0.1"
#: Rerun's default ports of the web viewer's HTTP server and of the gRPC server (taken when free).
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876
_WILDCARDS = ("0.0.0.0", "::")


def _check_host(host: str) -> str:
    try:
        return str(ipaddress.ip_address(host))
    except ValueError:
        raise ValueError(
            f"host must be an IP address to listen on ({DEFAULT_HOST}: this machine only; 0.0.0.0 or ::: every "
            f"interface), got {host!r}"
        ) from None


def _family(host: str) -> int:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def _free(host: str, port: int) -> bool:
    with socket.socket(_family(host), socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _any_free_port(host: str) -> int:
    with socket.socket(_family(host), socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _choose_port(name: str, port: int | None, default: int, host: str, taken: set[int]) -> int:
    if port is None:
        return default if default not in taken and _free(host, default) else _any_free_port(host)
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"{name} must be an integer in [0, 65535] (0: a free port), got {port!r}")
    if port == 0:
        return _any_free_port(host)
    if port in taken or not _free(host, port):
        raise ValueError(f"{name} {port} on {host} is already in use; choose another, or 0 for a free port")
    return port


def _url_host(host: str) -> str:
    """The host a browser uses to reach servers listening on ``host``."""
    name = socket.gethostname() if host in _WILDCARDS else host
    return f"[{name}]" if ":" in name else name


def _rerun_executable() -> list[str]:
    """The ``rerun`` binary itself: the ``rerun`` script of the wheel only runs it as a child of its own, which a
    signal to the script does not end (``RERUN_CLI_PATH`` overrides it, as for that script)."""
    if os.environ.get("RERUN_CLI_PATH"):
        return [os.environ["RERUN_CLI_PATH"]]
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).with_name("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if binary.is_file():
            return [str(binary)]
    return [sys.executable, "-m", "rerun_cli"]


def _reachable(host: str, port: int) -> bool:
    target = "127.0.0.1" if host == "0.0.0.0" else "::1" if host == "::" else host
    try:
        with socket.create_connection((target, port), timeout=0.5):
            return True
    except OSError:
        return False


class WebViewer:
    """A running ``rerun --serve-web`` process (:func:`serve_web_viewer` starts it).

    Attributes
    ----------
    path
        The recording it serves, or None (a live stream is sent to :attr:`grpc_url`).
    host
        The address both servers listen on.
    web_port, grpc_port
        The ports of the HTTP server (the viewer page) and of the gRPC server (the data).
    url
        The address to open in a browser: the page, told where its data is (``?url=rerun+http://...``).
    grpc_url
        The gRPC server's proxy address, for ``rr.RecordingStream.connect_grpc``.
    process
        The ``rerun`` process.
    """

    def __init__(self, *, path: Path | None, host: str, web_port: int, grpc_port: int, process, log: Path) -> None:
        self.path, self.host, self.web_port, self.grpc_port = path, host, web_port, grpc_port
        self.process, self.log = process, log
        self._tail: str | None = None  # the process's output, kept when its log file is removed
        where = _url_host(host)
        self.grpc_url = f"rerun+http://{where}:{grpc_port}/proxy"
        self.url = f"http://{where}:{web_port}/?url={quote(self.grpc_url, safe='')}"

    @property
    def local_only(self) -> bool:
        """True when only this machine can reach the servers (a loopback ``host``)."""
        return ipaddress.ip_address(self.host).is_loopback

    def banner(self) -> str:
        """What ``quadsim view --web`` prints when the viewer is up: the URL, where it listens and how to reach it."""
        what = f"Rerun web viewer of {self.path}" if self.path is not None else "Rerun web viewer"
        lines = [f"{what}: {self.url}"]
        if self.local_only:
            lines.append(
                f"listening on {self.host} only (ports {self.web_port} and {self.grpc_port}): this machine alone can "
                f"open it; from another, forward both ports (ssh -L {self.web_port}:127.0.0.1:{self.web_port} -L "
                f"{self.grpc_port}:127.0.0.1:{self.grpc_port} HOST) or pass --host 0.0.0.0 to listen on every "
                "interface"
            )
        else:
            lines.append(
                f"listening on {self.host} (ports {self.web_port} and {self.grpc_port}): anyone who can reach this "
                "machine can open this recording"
            )
        return "\n".join(lines)

    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, *, timeout: float = 10.0) -> None:
        """End the ``rerun`` process (SIGTERM, then SIGKILL after ``timeout`` s); does nothing if it has ended."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        atexit.unregister(self.stop)
        if self._tail is None:
            self._tail = self._output()
            self.log.unlink(missing_ok=True)

    def __enter__(self) -> WebViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _output(self) -> str:
        if self._tail is not None:
            return self._tail
        try:
            return self.log.read_text(errors="replace").strip()
        except OSError:
            return ""


def serve_web_viewer(
    path: str | Path | None = None,
    *,
    host: str = DEFAULT_HOST,
    web_port: int | None = None,
    grpc_port: int | None = None,
    timeout: float = 30.0,
) -> WebViewer:
    """Serve Rerun's web viewer of the recording ``path`` (or, with ``path=None``, of whatever is sent to it).

    Returns once both servers accept connections.

    Parameters
    ----------
    path
        A ``.rrd`` file, checked first (:func:`quadsim.simulation.recording.check_rrd`: ``FileNotFoundError`` or
        :class:`~quadsim.simulation.recording.RecordingFileError`); None for a live stream.
    host
        The IP address both servers listen on: ``127.0.0.1`` (default) this machine only, ``0.0.0.0`` or ``::``
        every interface.
    web_port, grpc_port
        The ports of the viewer page and of the data: None for Rerun's default (9090, 9876) if free, else a free
        port; 0 for a free port; otherwise that port, which must be free.
    timeout
        How long to wait for the servers to come up (s, > 0).

    Returns
    -------
    WebViewer
        The running server: its ``url`` to open, ``grpc_url`` to send to, and ``stop()``.

    Raises
    ------
    ValueError
        A host that is not an IP address, a port out of [0, 65535] or already in use, a non-positive timeout.
    RuntimeError
        The ``rerun`` process ended or did not serve within ``timeout`` (its output is in the message).
    """
    host = _check_host(host)
    if not timeout > 0:
        raise ValueError(f"timeout must be > 0 s, got {timeout!r}")
    if path is not None:
        from quadsim.simulation.recording import check_rrd

        path = Path(path)
        check_rrd(path)
    web = _choose_port("web_port", web_port, DEFAULT_WEB_PORT, host, set())
    grpc = _choose_port("grpc_port", grpc_port, DEFAULT_GRPC_PORT, host, {web})
    command = [*_rerun_executable(), *([str(path)] if path is not None else [])]
    command += ["--serve-web", "--bind", host, "--port", str(grpc), "--web-viewer-port", str(web)]
    preexec = None
    if sys.platform.startswith("linux"):  # the kernel ends it with this process (imported before the fork)
        from quadsim.simulation.lifetime import die_with_parent

        preexec = functools.partial(die_with_parent, os.getpid(), mechanism="prctl")
    fd, log_name = tempfile.mkstemp(prefix="quadsim-web-viewer-", suffix=".log")
    log = Path(log_name)
    with os.fdopen(fd, "wb") as out:
        process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
            preexec_fn=preexec,
        )  # fmt: skip
    viewer = WebViewer(path=path, host=host, web_port=web, grpc_port=grpc, process=process, log=log)
    atexit.register(viewer.stop)
    deadline = time.monotonic() + timeout
    while not (_reachable(host, web) and _reachable(host, grpc)):
        if process.poll() is not None or time.monotonic() > deadline:
            viewer.stop()
            state = f"ended with status {process.returncode}" if process.returncode else f"did not serve in {timeout} s"
            raise RuntimeError(f"the Rerun web viewer ({' '.join(command)}) {state}: {viewer._output()[-2000:]}")
        time.sleep(0.1)
    return viewer


def serve_until_interrupted(
    path: str | Path,
    *,
    host: str = DEFAULT_HOST,
    web_port: int | None = None,
    grpc_port: int | None = None,
    out: TextIO | None = None,
) -> int:
    """Serve the web viewer of ``path`` (:func:`serve_web_viewer`), print its banner and wait until Ctrl-C.

    Returns the exit status: 0 after Ctrl-C, 1 if the ``rerun`` process ended by itself.
    """
    out = sys.stdout if out is None else out
    viewer = serve_web_viewer(path, host=host, web_port=web_port, grpc_port=grpc_port)
    try:  # the banner inside: a Ctrl-C that comes the moment it is printed is caught too, not only one in wait()
        print(viewer.banner(), file=out)
        print("Ctrl-C stops it", file=out, flush=True)
        status = viewer.process.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        viewer.stop()
    print(f"error: the Rerun web viewer ended with status {status}: {viewer._output()[-2000:]}", file=sys.stderr)
    return 1


def add_arguments(parser: argparse.ArgumentParser, *, web_flag: bool = True) -> None:
    """The options of ``quadsim view`` for the web viewer: ``--web`` (unless ``web_flag`` is False), ``--host``,
    ``--port``, ``--grpc-port``."""
    if web_flag:
        parser.add_argument(
            "--web", action="store_true",
            help="serve Rerun's web viewer over HTTP and print its URL (for machines without a display)",
        )  # fmt: skip
    parser.add_argument(
        "--host", default=DEFAULT_HOST,
        help=f"--web: the address to listen on (default {DEFAULT_HOST}, this machine only; 0.0.0.0: every interface)",
    )  # fmt: skip
    parser.add_argument(
        "--port", type=int, default=None,
        help=f"--web: the viewer page's HTTP port (default {DEFAULT_WEB_PORT}, or a free one if taken; 0: a free one)",
    )  # fmt: skip
    parser.add_argument(
        "--grpc-port", type=int, default=None,
        help=f"--web: the port the page reads the recording from (default {DEFAULT_GRPC_PORT}, or a free one)",
    )  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m quadsim.simulation.web_viewer FILE.rrd [--host H] [--port P] [--grpc-port G]``: as ``quadsim view
    FILE.rrd --web``."""
    parser = argparse.ArgumentParser(prog="python -m quadsim.simulation.web_viewer", description=main.__doc__)
    parser.add_argument("file", help=".rrd file")
    add_arguments(parser, web_flag=False)
    args = parser.parse_args(argv)
    try:
        return serve_until_interrupted(args.file, host=args.host, web_port=args.port, grpc_port=args.grpc_port)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
