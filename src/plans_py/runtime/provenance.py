"""What made an output file: command, configuration, seed, code version, backend."""

from __future__ import annotations

import datetime
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

import plans_py


def code_version() -> str:
    """The package version, plus the git commit when running from a checkout."""
    root = Path(plans_py.__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{plans_py.__version__}+{commit}" if commit else plans_py.__version__


def provenance(command: str, **details: Any) -> dict[str, Any]:
    return {
        "command": command,
        "argv": sys.argv,
        "code_version": code_version(),
        "python": platform.python_version(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        **details,
    }
