"""A MuJoCo scene's MJCF files, for a recording's attachments (shared by the envs and the record room; plain
XML reading, no MuJoCo import)."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from xml.etree import ElementTree

log = logging.getLogger(__name__)


def mjcf_attachments(model_path: str | Path) -> list[tuple[str, bytes, str]]:
    """``model_path`` and every file it ``<include>``s, recursively, as ``(mjcf/<name>, bytes, media type)``
    triples for a recording's attachments, ``<name>`` the path relative to the scene's folder (``../`` for a file
    outside it). As in MuJoCo, an include's path is relative to the main file's folder, as given (symlinks not
    followed); a file that is missing, or that this XML parser cannot read (MuJoCo's is more lenient), is skipped
    or attached without following its includes, with a warning."""
    main = Path(os.path.abspath(model_path))
    if not main.is_file():
        raise FileNotFoundError(f"MJCF model not found: {model_path}")
    seen: dict[Path, Path] = {}  # real file -> the path MuJoCo reaches it by (the attachment's name)
    todo = [main]
    while todo:
        p = todo.pop(0)
        if (real := p.resolve()) in seen:
            continue
        if not p.is_file():
            log.warning("MJCF include %s (of %s) not found: not attached", p, main)
            continue
        seen[real] = p
        try:
            todo += [Path(os.path.normpath(main.parent / i.get("file", "")))
                     for i in ElementTree.parse(p).getroot().iter("include")]
        except (ElementTree.ParseError, LookupError, ValueError) as err:  # LookupError: an unknown encoding
            log.warning("%s: attached without following its includes (not readable here: %s)", p, err)
    return [(f"mjcf/{Path(os.path.relpath(p, main.parent)).as_posix()}", p.read_bytes(), "application/xml")
            for p in seen.values()]
