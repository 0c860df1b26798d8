"""A real X server for the viewer tests: Xvfb on a free display, plus xdotool.

``xvfb_server`` (session scope) starts ``Xvfb -screen 0 1280x1024x24`` on a
display number the server picks itself (``-displayfd``, so parallel runs never
collide) and kills it at the end; ``xvfb`` points ``DISPLAY`` at it for one
test (and the subprocesses it starts). They skip only where Xvfb is not
installed *and* the run is not CI: with ``CI`` set (CI sets ``CI=true``) a
missing Xvfb is a failure, so the viewer tests cannot silently stop running there.

Load the fixtures in a test module with ``pytest_plugins = ("xvfb",)``.
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

import pytest

SCREEN = "1280x1024x24"


def _in_ci() -> bool:
    return os.environ.get("CI", "").lower() not in ("", "0", "false", "no")


def need(tool: str) -> str:
    """Path of ``tool``; skip the test without it, or fail it under CI."""
    path = shutil.which(tool)
    if path is None:
        message = f"{tool} is not installed (apt-get install xvfb xdotool)"
        if _in_ci():
            pytest.fail(f"{message}; CI must run the viewer tests", pytrace=False)
        pytest.skip(message)
    return path


@dataclass
class XServer:
    display: str  # ":N"
    process: subprocess.Popen

    def env(self, **extra: str) -> dict[str, str]:
        """An environment for a subprocess that talks to this server only."""
        env = dict(os.environ, DISPLAY=self.display, **extra)
        env.pop("WAYLAND_DISPLAY", None)
        return env

    def xdotool(self, *args: str, timeout: float = 10.0) -> str:
        """Run xdotool against this server; its stdout."""
        done = subprocess.run(
            [need("xdotool"), *args], env=self.env(), capture_output=True, text=True,
            timeout=timeout,
        )
        if done.returncode != 0:
            raise AssertionError(f"xdotool {' '.join(args)} failed: {done.stderr.strip()}")
        return done.stdout


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the test process dies, however it dies (an X
    error makes Xlib exit the process, and no fixture teardown runs then)."""
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def start_xvfb(screen: str = SCREEN, timeout: float = 10.0) -> XServer:
    """Start Xvfb on a display number of its own choosing; return once it accepts clients."""
    binary = need("Xvfb")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [binary, "-displayfd", str(write_fd), "-screen", "0", screen,
         "-nolisten", "tcp", "-noreset"],
        pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        preexec_fn=_die_with_parent,
    )
    os.close(write_fd)
    number = b""
    deadline = time.monotonic() + timeout
    try:
        # Xvfb writes the display number to the fd once it is ready for clients.
        while not number.endswith(b"\n"):
            left = deadline - time.monotonic()
            ready, _, _ = select.select([read_fd], [], [], max(left, 0))
            if not ready:
                raise RuntimeError(f"Xvfb did not start within {timeout:g} s")
            chunk = os.read(read_fd, 16)
            if not chunk:
                err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
                raise RuntimeError(f"Xvfb exited ({proc.wait()}): {err.strip()}")
            number += chunk
    except BaseException:
        stop_xvfb(proc)
        raise
    finally:
        os.close(read_fd)
    return XServer(f":{int(number)}", proc)


def stop_xvfb(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    if proc.stderr:
        proc.stderr.close()


@pytest.fixture(scope="session")
def xvfb_server():
    """A running Xvfb for the whole session (started on first use)."""
    server = start_xvfb()
    try:
        yield server
    finally:
        stop_xvfb(server.process)


@pytest.fixture
def xvfb(xvfb_server, monkeypatch):
    """The session's Xvfb, with ``DISPLAY`` pointing at it for this test only
    (tests that check the no-display paths must not see it)."""
    monkeypatch.setenv("DISPLAY", xvfb_server.display)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)  # glfw must pick X11: this server
    return xvfb_server
