"""What a recording says about where it came from: tactrl version, git revision, MJCF files."""

from __future__ import annotations

import re
import subprocess
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def git_revision() -> dict[str, str]:
    """``{"revision": sha or "unknown", "dirty": "true"/"false"/"unknown"}`` of the tactrl checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
        return {"revision": sha, "dirty": "true" if status.strip() else "false"}
    except (OSError, subprocess.SubprocessError):
        return {"revision": "unknown", "dirty": "unknown"}


_INCLUDE = re.compile(r"<include\s+[^>]*file\s*=\s*\"([^\"]+)\"")


def mjcf_files(model_path: str | Path) -> list[Path]:
    """``model_path`` and every file it ``<include>``s (recursively, relative to the including file)."""
    seen: list[Path] = []
    todo = [Path(model_path).resolve()]
    while todo:
        p = todo.pop(0)
        if p in seen or not p.is_file():
            continue
        seen.append(p)
        for inc in _INCLUDE.findall(p.read_text(errors="replace")):
            todo.append((p.parent / inc).resolve())
    return seen


def tactrl_version() -> str:
    try:
        from .. import __version__

        return str(__version__)
    except ImportError:  # a stale editable install can import tactrl as a namespace package
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("tactrl")
        except PackageNotFoundError:
            return "unknown"
