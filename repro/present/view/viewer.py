"""Opening a view: the native viewer (`spawn_viewer`), the web viewer (`serve_web`), a headless
screenshot (`screenshot`), and finding the ``rerun`` binary (`rerun_executable`).

Every viewer process binds 127.0.0.1 on a free port (never 0.0.0.0, never rerun's default ports,
which another viewer may hold) and a failure to start is one line (`ViewerError`, or a
RuntimeError for screenshots) with the viewer's own error line.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from repro.core import safeio
from repro.present.view.style import TIMELINE_REPLAY


def rerun_executable() -> str:
    """The ``rerun`` viewer binary of the installed rerun-sdk (else a ``rerun`` on PATH).

    The binary itself, not the ``.venv/bin/rerun`` Python wrapper: the wrapper runs the binary
    as a child process, so stopping the wrapper would leave the viewer running.
    """
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).resolve().parent / "rerun"
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    except ImportError:
        pass
    here = Path(sys.executable).parent / "rerun"
    if here.is_file():
        return str(here)
    found = shutil.which("rerun")
    if found is None:
        raise FileNotFoundError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def _check_rrd(rrd: str | os.PathLike[str]) -> Path:
    p = Path(rrd)
    if not p.is_file():
        raise FileNotFoundError(f"no such .rrd file: {p}")
    return p


NO_DISPLAY = (
    "no display for the native viewer (DISPLAY and WAYLAND_DISPLAY are not set); use --serve "
    "for the web viewer, or open the .rrd on a machine with a display"
)


class ViewerError(RuntimeError):
    """The Rerun viewer could not start or serve (one line saying why)."""


def display_available() -> bool:
    """Whether a native window can open (an X11 or Wayland display, or macOS / Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


def _last_line(log: Any) -> str:
    log.seek(0)
    text = log.read().decode(errors="replace")
    text = re.sub(r"\x1b\[[0-9;]*m", "", text)
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("Error")]
    return (errors or lines or ["no output"])[-1]


def _start(cmd: list[str]) -> tuple[subprocess.Popen[bytes], Any]:
    log = tempfile.TemporaryFile()
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env)
    return proc, log


def _exited(proc: subprocess.Popen[bytes], log: Any) -> ViewerError:
    return ViewerError(f"the rerun viewer exited with code {proc.returncode}: {_last_line(log)}")


def _await(
    proc: subprocess.Popen[bytes],
    log: Any,
    ready: Callable[[], bool],
    timeout: float,
    interval: float,
    failure: str,
    what: str = "rerun viewer",
) -> None:
    """Polls ``ready()`` (an OSError counts as not yet) every `interval` s until it is true;
    a ViewerError when the process exits first (its last line) or after `timeout` s ("the
    `what` `failure` in `timeout` s"). On any failure the process is stopped; the log is
    closed either way."""
    deadline = time.monotonic() + timeout
    try:
        while True:
            if proc.poll() is not None:
                raise _exited(proc, log)
            try:
                if ready():
                    return
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise ViewerError(f"the {what} {failure} in {timeout:g} s")
            time.sleep(interval)
    except BaseException:
        if proc.poll() is None:
            proc.terminate()
            proc.wait()
        raise
    finally:
        log.close()


def spawn_viewer(rrd: str | os.PathLike[str], *, startup: float = 3.0) -> subprocess.Popen[bytes]:
    """Open the native viewer on ``rrd``; returns the process once it has run ``startup`` s.

    The viewer's own gRPC server listens on 127.0.0.1 on a free port (never 0.0.0.0, and never
    an existing viewer's port 9876, which would receive the recording instead).

    Raises
    ------
    ViewerError
        No display is available, or the viewer exited during start-up (its error line).
    """
    src = _check_rrd(rrd)
    if not display_available():
        raise ViewerError(NO_DISPLAY)
    cmd = [rerun_executable(), str(src), "--bind", "127.0.0.1", "--port", str(_free_port())]
    proc, log = _start(cmd)
    deadline = time.monotonic() + startup
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise _exited(proc, log)
        time.sleep(0.1)
    log.close()
    return proc


def spawn_live_viewer(*, timeout: float = 20.0) -> tuple[subprocess.Popen[bytes], str]:
    """Open an empty native viewer for a live stream: (its process, the gRPC URL to connect to).

    The viewer's gRPC server listens on 127.0.0.1 on a free port; this returns once it accepts
    connections. The viewer is left running (the user closes it).

    Raises
    ------
    ViewerError
        No display is available, or the viewer exited or did not listen within ``timeout`` s.
    """
    if not display_available():
        raise ViewerError(NO_DISPLAY)
    port = _free_port()
    proc, log = _start([rerun_executable(), "--bind", "127.0.0.1", "--port", str(port)])

    def listening() -> bool:
        with socket.create_connection(("127.0.0.1", port), timeout=1):
            return True

    _await(proc, log, listening, timeout, 0.1, f"did not listen on {port}")
    return proc, f"rerun+http://127.0.0.1:{port}/proxy"


@dataclass
class WebViewer:
    """A running ``rerun --serve-web`` process and the address it serves."""

    process: subprocess.Popen[bytes]
    url: str
    web_port: int
    grpc_port: int

    def terminate(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def serve_web(
    rrd: str | os.PathLike[str],
    bind: str = "127.0.0.1",
    *,
    web_port: int | None = None,
    grpc_port: int | None = None,
    timeout: float = 30.0,
) -> WebViewer:
    """Serve ``rrd`` to a browser: ``rerun --serve-web FILE.rrd --bind BIND``, checked.

    Rerun binds 0.0.0.0 unless told, hence the explicit loopback default; ports default to free
    ones (rerun's 9090 and 9876 may be taken). Returns once the web viewer answers HTTP; stop
    it with ``terminate()``.

    Raises
    ------
    ViewerError
        The viewer exited (a busy port, ...) or did not answer within ``timeout`` seconds.
    """
    src = _check_rrd(rrd)
    web_port = _free_port() if web_port is None else int(web_port)
    grpc_port = _free_port() if grpc_port is None else int(grpc_port)
    cmd = [rerun_executable(), "--serve-web", str(src), "--bind", bind]
    cmd += ["--web-viewer-port", str(web_port), "--port", str(grpc_port)]
    proc, log = _start(cmd)
    host = f"[{bind}]" if ":" in bind else bind
    base = f"http://{host}:{web_port}"
    proxy = urllib.parse.quote(f"rerun+http://{host}:{grpc_port}/proxy", safe="")

    def answering() -> bool:
        with urllib.request.urlopen(base + "/", timeout=2) as response:
            return response.status == 200 and proc.poll() is None

    _await(proc, log, answering, timeout, 0.2, f"did not answer at {base}", "rerun web viewer")
    return WebViewer(proc, f"{base}/?url={proxy}", web_port, grpc_port)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def screenshot(
    rrd: str | os.PathLike[str],
    png: str | os.PathLike[str],
    *,
    size: tuple[int, int] = (1600, 1000),
    timeout: float = 120.0,
    settle: float = 0.0,
    at: tuple[str, float] | None = None,
) -> Path:
    """Render the viewer with the file's default blueprint, headlessly, and save a PNG.

    Starts ``rerun --headless`` (its gRPC server bound to 127.0.0.1 on a free port), opens
    ``rrd`` through `rerun.experimental.ViewerClient` (which waits for the initial load; the
    CLI's ``--screenshot-to`` fires before a larger file has loaded and shows empty views),
    moves the time cursor to ``at`` = (timeline, value) if given (a sequence number, or
    seconds on ``replay_time``), waits ``settle`` seconds and then until two screenshots half a
    second apart are identical (the viewer fetches chunks lazily, so the first frames can be
    half drawn), saves the last one and stops the viewer. Needs a Vulkan
    driver; on a machine without a GPU, Mesa's CPU driver (Debian/Ubuntu package
    ``mesa-vulkan-drivers``). The ViewerClient API is marked experimental in rerun-sdk 0.41.

    Raises
    ------
    RuntimeError
        The viewer failed to start, timed out or wrote no image (the message says which).
    """
    from rerun.experimental import ViewerClient

    src, out = _check_rrd(rrd).resolve(), Path(png).resolve()
    port = _free_port()
    deadline = time.monotonic() + timeout
    proc = _start_headless(port, size)
    try:
        client = _connect(ViewerClient, proc, port, deadline, timeout)
        client.open(str(src))
        while not client.get_state().recordings:
            if time.monotonic() > deadline:
                raise RuntimeError(f"rerun viewer did not load {src} within {timeout:.0f} s")
            time.sleep(0.2)
        if at is not None:
            _set_cursor(client, at)
        if settle > 0:
            time.sleep(settle)
        image = _settled_image(client, deadline, timeout)
        with safeio.atomic_output(out, force=True, inputs=[src]) as tmp:
            tmp.write_bytes(image)
    except (RuntimeError, OSError):
        raise
    except Exception as exc:
        raise RuntimeError(f"rerun screenshot failed: {str(exc).strip().splitlines()[0]}") from exc
    finally:
        _stop_headless(proc)
    if not out.is_file():
        raise RuntimeError(f"rerun screenshot failed: the viewer wrote no {out}")
    return out


def _start_headless(port: int, size: tuple[int, int]) -> subprocess.Popen[str]:
    """``rerun --headless`` with its gRPC server on 127.0.0.1:``port`` (stderr kept)."""
    cmd = [
        rerun_executable(),
        "--headless",
        "--port",
        str(port),
        "--bind",
        "127.0.0.1",
        "--hide-welcome-screen",
        "--window-size",
        f"{size[0]}x{size[1]}",
    ]
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    return subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, text=True
    )


def _connect(
    viewer_client: Any, proc: subprocess.Popen[str], port: int, deadline: float, timeout: float
) -> Any:
    """A ``viewer_client`` (`rerun.experimental.ViewerClient`) of the headless viewer, once it
    listens (it may exit instead)."""
    client = None
    while client is None:
        if proc.poll() is not None:
            err = (proc.stderr.read() if proc.stderr else "").strip().splitlines()
            raise RuntimeError(
                "rerun viewer exited with code "
                f"{proc.returncode}: {err[-1] if err else 'no output'}"
            )
        if time.monotonic() > deadline:
            raise RuntimeError(f"rerun viewer did not start within {timeout:.0f} s")
        try:
            client = viewer_client.connect(f"rerun+http://127.0.0.1:{port}/proxy")
            client.get_state()
        except Exception:  # not listening yet
            client = None
            time.sleep(0.2)
    return client


def _set_cursor(client: Any, at: tuple[str, float]) -> None:
    """Move the time cursor to ``at`` = (timeline, value) and pause there."""
    timeline, value = at
    if timeline == TIMELINE_REPLAY:
        client.set_time(timeline, duration=float(value), play_state="paused")
    else:
        client.set_time(timeline, sequence=int(value), play_state="paused")


def _settled_image(client: Any, deadline: float, timeout: float) -> bytes:
    """A screenshot once two consecutive ones are identical.

    The viewer fetches chunks lazily after `open` returns: wait until everything is drawn and
    the loading indicators are gone.
    """
    previous, image = b"", client.take_screenshot()
    while image != previous:
        if time.monotonic() > deadline:
            raise RuntimeError(f"rerun viewer kept changing for {timeout:.0f} s")
        time.sleep(0.5)
        previous, image = image, client.take_screenshot()
    return image


def _stop_headless(proc: subprocess.Popen[str]) -> None:
    """Stop the headless viewer (terminate, then kill after 10 s) and close its stderr."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    if proc.stderr is not None:
        proc.stderr.close()
