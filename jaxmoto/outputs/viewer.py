"""Start a rerun viewer that listens on one chosen address -- loopback unless told otherwise.

``rerun.spawn`` starts the viewer with rerun's default bind address, 0.0.0.0 (every network
interface), and has no bind parameter (rerun-io/rerun#5882): on a shared machine anyone on the
network could then read a survey's stream and push data into the viewer.  So
:class:`jaxmoto.outputs.rerun.SurveyStream` (mode ``"spawn"``) starts the ``rerun`` executable itself,
with ``--bind 127.0.0.1`` by default, and connects to it over gRPC.

Without a display (Linux with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set) a viewer window
cannot open and the viewer exits; the executable is then started with ``--serve-grpc`` instead:
a gRPC server without a window that buffers the stream (up to ``--server-memory-limit``) for a
viewer that connects to it, e.g. ``rerun rerun+http://127.0.0.1:9876/proxy`` on the same
machine, or from elsewhere through ``ssh -L 9876:127.0.0.1:9876 HOST``.

The started process runs in its own session, like the viewer of ``rerun.spawn``
(``detach_process=True``): it outlives the survey, so the results stay on screen, and a Ctrl-C
that stops the survey does not close it.  Close its window, or :meth:`Viewer.stop` it.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DEFAULT_PORT", "LOOPBACK", "Viewer", "check_bind", "check_port", "connect_spawned", "find_executable",
           "has_display",
           "start_viewer"]  # fmt: skip

#: The address a spawned viewer listens on unless another one is asked for: this machine only.
LOOPBACK = "127.0.0.1"
#: rerun's default gRPC port.
DEFAULT_PORT = 9876
#: Seconds :func:`start_viewer` waits for the viewer to accept connections.
START_TIMEOUT = 30.0


@dataclass
class Viewer:
    """A started rerun viewer (or window-less gRPC server, ``headless``) and where it listens."""

    process: subprocess.Popen
    #: The address it listens on (``--bind``) and its port.
    bind: str
    port: int
    #: The gRPC URL a recording connects to (on loopback when ``bind`` is a wildcard address).
    url: str
    #: True: started with ``--serve-grpc`` (no window), for want of a display.
    headless: bool
    #: Its stdout and stderr.
    log_path: Path

    def stop(self, timeout: float = 10.0) -> None:
        """Terminate the process (and its session, which holds any wrapper script's child); idempotent.

        Parameters
        ----------
        timeout : float
            Seconds to wait after SIGTERM before SIGKILL (default 10).
        """
        if self.process.poll() is not None:
            return
        _signal(self.process, signal.SIGTERM)
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            _signal(self.process, signal.SIGKILL)
            self.process.wait()


def _signal(proc, sig) -> None:
    try:
        os.killpg(proc.pid, sig) if hasattr(os, "killpg") else proc.send_signal(sig)
    except ProcessLookupError:
        pass


def find_executable() -> str:
    """Path of the ``rerun`` executable: ``RERUN_CLI_PATH``, else the binary inside rerun-sdk's
    ``rerun_cli`` package, else a ``rerun`` next to the Python interpreter or on ``PATH``.

    The binary is preferred to the ``rerun`` console script because that script is a Python
    process whose child would be the actual viewer.  ``rerun.spawn`` only searches ``PATH``,
    which misses a virtual environment that is not activated.

    Raises
    ------
    RuntimeError
        When none is found.
    """
    suffix = ".exe" if sys.platform.startswith("win") else ""
    override = os.environ.get("RERUN_CLI_PATH")  # the override rerun_cli's own launcher honours
    if override:
        if not (os.path.isfile(override) and os.access(override, os.X_OK)):
            raise RuntimeError(f"RERUN_CLI_PATH={override} is not an executable file")
        return override
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.submodule_search_locations:
        pkg = Path(next(iter(spec.submodule_search_locations)))
        for cand in (pkg / "Rerun.app" / "Contents" / "MacOS" / "Rerun", pkg / f"rerun{suffix}"):
            if cand.is_file() and os.access(cand, os.X_OK):
                return str(cand)
    beside = Path(sys.executable).parent / f"rerun{suffix}"
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    found = shutil.which("rerun")
    if found:
        return found
    raise RuntimeError(
        f"rerun viewer executable not found (not in rerun-sdk's rerun_cli package, next to {sys.executable} "
        "or on PATH): pip install 'jaxmoto[rerun]', or set RERUN_CLI_PATH"
    )


def has_display() -> bool:
    """False on Linux (and other X11/Wayland systems) with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set."""
    if sys.platform.startswith(("win", "darwin")):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def check_bind(bind: str) -> str:
    """``bind`` if it is an IP address literal (what ``rerun --bind`` takes), else a ValueError."""
    try:
        return str(ipaddress.ip_address(bind))
    except ValueError:
        raise ValueError(f"rerun bind address must be an IP address such as 127.0.0.1 or ::1, got {bind!r}") from None


def check_port(port) -> int:
    """``port`` as an int in 1..65535, else a ValueError (0, "any free port", is not offered:
    the port would then have to be read back from the viewer's log)."""
    try:
        p = int(port)
    except (TypeError, ValueError):
        raise ValueError(f"rerun viewer port must be a number in 1..65535, got {port!r}") from None
    if not 1 <= p <= 65535:
        raise ValueError(f"rerun viewer port must be a number in 1..65535, got {port!r}")
    return p


def _connect_host(bind: str) -> str:
    ip = ipaddress.ip_address(bind)
    if ip.is_unspecified:  # 0.0.0.0 / :: listen on loopback too; reach them there
        return LOOPBACK if ip.version == 4 else "::1"
    return bind


def _port_free(bind: str, port: int) -> bool:
    family = socket.AF_INET6 if ipaddress.ip_address(bind).version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        # As servers do: a port held only by connections in TIME_WAIT is free; one with a listener is not.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def start_viewer(port: int = DEFAULT_PORT, bind: str = LOOPBACK, *, headless: bool | None = None,
                 timeout: float = START_TIMEOUT) -> Viewer:  # fmt: skip
    """Start ``rerun --bind BIND --port PORT`` and wait until it accepts connections.

    Parameters
    ----------
    port : int
        TCP port of its gRPC server (default 9876).
    bind : str
        IP address it listens on (default ``"127.0.0.1"``: this machine only).  ``"0.0.0.0"``
        or ``"::"`` (every interface) lets anyone who can reach the machine read the stream and
        push data into the viewer.
    headless : bool, optional
        True: a gRPC server without a window (``--serve-grpc``).  Default: when there is no
        display (:func:`has_display`).
    timeout : float
        Seconds to wait for it to accept connections (default 30).

    Raises
    ------
    ValueError
        For a bad ``bind`` or ``port``.
    RuntimeError
        When the executable is missing, the port is taken, or the process exits or is not
        accepting connections within ``timeout`` (then it is stopped).
    """
    bind, port = check_bind(bind), check_port(port)
    exe = find_executable()
    if not _port_free(bind, port):
        raise RuntimeError(
            f"port {port} on {bind} is taken (a viewer of an earlier run?): stream to it with --rerun connect "
            f"rerun+http://127.0.0.1:{port}/proxy, or spawn on another port with --rerun spawn PORT"
        )
    headless = (not has_display()) if headless is None else bool(headless)
    # The flags rerun.spawn passes (its default memory limits), plus the bind address it cannot pass.
    args = [exe, "--bind", bind, "--port", str(port), "--server-memory-limit", "1GiB"]
    args += ["--serve-grpc"] if headless else ["--memory-limit", "75%", "--expect-data-soon"]
    fd, log = tempfile.mkstemp(prefix=f"jaxmoto-rerun-{port}-", suffix=".log")
    env = dict(os.environ, RERUN_APP_ONLY="true")  # as rerun.spawn: no analytics opt-in banner
    with os.fdopen(fd, "wb") as out:
        proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)  # fmt: skip
    host = _connect_host(bind)
    viewer = Viewer(proc, bind, port, f"rerun+http://{_url_host(host)}:{port}/proxy", headless, Path(log))
    deadline = time.monotonic() + timeout
    while True:
        rc = proc.poll()
        if rc is not None:
            raise RuntimeError(f"rerun viewer exited on start-up (code {rc}): {_last_line(log)} (log {log})")
        try:
            with socket.create_connection((host, port), timeout=1.0):
                pass
            return viewer
        except OSError:
            pass
        if time.monotonic() > deadline:
            viewer.stop()
            raise RuntimeError(
                f"rerun viewer not accepting connections on {host}:{port} after {timeout:g} s (log {log})"
            )
        time.sleep(0.1)


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _last_line(log) -> str:
    text = re.sub(r"\x1b\[[0-9;]*m", "", Path(log).read_text(errors="replace"))  # rerun colours its log
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln.lower()]
    return (errors or lines or ["no output"])[-1]


def connect_spawned(recording, port: int = DEFAULT_PORT, bind: str = LOOPBACK) -> Viewer:
    """Start a viewer on ``bind:port`` (:func:`start_viewer`) and connect ``recording`` to it over
    gRPC; if the connection fails the viewer is stopped again (no viewer left behind that nothing
    streams to) and the error raised."""
    viewer = start_viewer(port, bind)
    try:
        recording.connect_grpc(viewer.url)
    except Exception:
        viewer.stop()
        raise
    return viewer
