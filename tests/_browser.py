"""Headless Chromium for the browser tests (tests marked ``browser``: skipped when it is absent)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

#: The reason a browser test gives when it is skipped.
NO_CHROMIUM = "headless Chromium not found (install chromium to run the browser test)"


def chromium() -> str | None:
    """The Chromium executable, or None."""
    return (
        shutil.which("chromium")
        or shutil.which("chromium-browser")
        or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
    )


def chromium_command(page: Path, tmp: Path, *options: str) -> list[str]:
    """Headless Chromium opening ``page`` with ``options``, its own profile, no background traffic."""
    return [
        chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp / ('profile-' + page.stem)}",
        *options,
        page.resolve().as_uri(),
    ]


def dump_dom(page: Path, tmp: Path, timeout: float = 60) -> str:
    """The DOM of ``page`` after Chromium has loaded it (and run its scripts), as HTML."""
    cmd = chromium_command(page, tmp, "--dump-dom")
    return subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=timeout).stdout
