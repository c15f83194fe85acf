"""Screenshots of a viewer page with headless Chromium (for tests and for figures).

:func:`screenshot` runs ``chromium --headless`` once on a URL (``http://127.0.0.1:...`` of a
live :class:`~hydrobs.viz.server.MeshcatServer`, or ``file://`` of an exported page), with a
fresh profile directory and the flags that keep it off the network, lets the page run for a
virtual-time budget and writes a PNG. The browser runs in its own process group, which is
killed if it overruns ``timeout_s``, so a test never hangs on it.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

from .server import ViewerError

#: Flags that work for Debian's Chromium on a machine without a display or network: no GPU,
#: no sandbox (containers), and no background traffic to hosts it cannot reach.
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--disable-extensions",
                  "--mute-audio", "--hide-scrollbars")


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable on PATH, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        p = shutil.which(name)
        if p:
            return p
    return None


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def screenshot(url: str, out: str | os.PathLike, *, size: tuple[int, int] = (800, 600),
               budget_ms: int = 6000, timeout_s: float = 90.0,
               chromium: str | None = None) -> Path:
    """Load ``url`` in headless Chromium, let it run ``budget_ms`` of virtual time and save a
    ``size`` = (width, height) PNG to ``out``. Raises :class:`ViewerError` if no browser is
    found, it fails, or it takes longer than ``timeout_s`` of real time (it is then killed)."""
    exe = chromium or find_chromium()
    if exe is None:
        raise ViewerError("no Chromium found on PATH; install it (Debian: apt-get install "
                          "chromium) to take screenshots")
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    with tempfile.TemporaryDirectory(prefix="hydrobs-chromium-") as profile:
        cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
               f"--window-size={int(size[0])},{int(size[1])}",
               f"--virtual-time-budget={int(budget_ms)}", f"--screenshot={out}", url]
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, start_new_session=True)
        try:
            log, _ = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            proc.communicate()
            raise ViewerError(f"headless Chromium did not finish within {timeout_s:g} s on "
                              f"{url[:120]}") from None
        finally:
            # helpers (zygote, GPU process) share the browser's own process group
            _kill_group(proc.pid)
            if proc.poll() is None:
                proc.wait()
    if proc.returncode != 0 or not out.is_file():
        tail = "\n".join(log.decode("utf-8", "replace").splitlines()[-6:])
        raise ViewerError(f"headless Chromium failed (exit {proc.returncode}) on "
                          f"{url[:120]}:\n{tail}")
    return out
