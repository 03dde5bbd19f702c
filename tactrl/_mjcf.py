"""A MuJoCo scene's MJCF files, for a recording's attachments (shared by the envs and the record room; plain
XML reading, no MuJoCo import)."""

from __future__ import annotations

import logging
from pathlib import Path
from xml.etree import ElementTree

log = logging.getLogger(__name__)


def mjcf_attachments(model_path: str | Path) -> list[tuple[str, bytes, str]]:
    """``model_path`` and every file it ``<include>``s, recursively, as ``(mjcf/<name>, bytes, media type)``
    triples for a recording's attachments (names relative to the scene's folder). As in MuJoCo, an include's
    path is relative to the main file's folder; a file that is missing or not parseable XML here (MuJoCo's
    parser is more lenient) is skipped or attached without following its includes, with a warning."""
    main = Path(model_path).resolve()
    if not main.is_file():
        raise FileNotFoundError(f"MJCF model not found: {model_path}")
    seen, todo = [], [main]
    while todo:
        p = todo.pop(0)
        if p in seen:
            continue
        if not p.is_file():
            log.warning("MJCF include %s (of %s) not found: not attached", p, main)
            continue
        seen.append(p)
        try:
            todo += [(main.parent / i.get("file", "")).resolve() for i in ElementTree.parse(p).getroot().iter("include")]
        except ElementTree.ParseError as err:
            log.warning("%s: attached without following its includes (not parseable here: %s)", p, err)
    return [(f"mjcf/{f.relative_to(main.parent).as_posix() if f.is_relative_to(main.parent) else f.name}",
             f.read_bytes(), "application/xml") for f in seen]
