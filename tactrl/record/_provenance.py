"""What a recording says about where it came from: tactrl version, git revision, MJCF files."""

from __future__ import annotations

import subprocess
from functools import lru_cache
from pathlib import Path
from xml.etree import ElementTree


@lru_cache(maxsize=1)
def git_revision() -> dict[str, str]:
    """``{"revision": sha or "unknown", "dirty": "true"/"false"/"unknown"}`` of the tactrl checkout."""
    git = ["git", "-C", str(Path(__file__).resolve().parents[2])]

    def run(*args: str) -> str:
        return subprocess.run(git + list(args), capture_output=True, text=True, timeout=10, check=True).stdout.strip()

    try:
        return {"revision": run("rev-parse", "HEAD"),
                "dirty": str(bool(run("status", "--porcelain", "--untracked-files=no"))).lower()}
    except (OSError, subprocess.SubprocessError):
        return {"revision": "unknown", "dirty": "unknown"}


def mjcf_files(model_path: str | Path) -> list[Path]:
    """``model_path`` and every file it ``<include>``s (recursively, relative to the including file)."""
    seen: list[Path] = []
    todo = [Path(model_path).resolve()]
    while todo:
        p = todo.pop(0)
        if p not in seen and p.is_file():
            seen.append(p)
            todo += [(p.parent / i.get("file", "")).resolve() for i in ElementTree.parse(p).getroot().iter("include")]
    return seen


def tactrl_version() -> str:
    import tactrl

    return str(getattr(tactrl, "__version__", "unknown"))  # a stale editable install may import a namespace package
