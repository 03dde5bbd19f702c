"""Check a search config (``conf/search/*.yaml``) at start, before any rollout, naming the key."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ._cmaes import cmaes_config
from ._errors import SearchError
from ._more import more_config

_BUILDERS = {"tactrl.search.MORE": more_config, "tactrl.search.CMAES": cmaes_config}


def check_search_config(cfg: Mapping[str, Any], *, dim: int = 1, prefix: str = "search") -> dict[str, Any]:
    """Validate a search config mapping (``_target_`` and the constructor's keyword arguments) and
    return the ``config`` the search will have.

    Raises :class:`SearchError` with ``key`` ``"<prefix>.<key>"`` for an unknown target, an unknown key
    or a value out of range; ``dim`` is the parameter dimension the recipe will search (checked too).
    """
    target = cfg.get("_target_")
    if target not in _BUILDERS:
        raise SearchError(f"expected one of {sorted(_BUILDERS)}, got {target!r}", key=f"{prefix}._target_")
    kwargs = {str(k): v for k, v in cfg.items() if not str(k).startswith("_")}
    build = _BUILDERS[target]
    allowed = set(build.__kwdefaults__ or {}) - {"dim"}
    for key in kwargs:
        if key not in allowed:
            raise SearchError(f"not an option of {target} (options: {sorted(allowed)})", key=f"{prefix}.{key}")
    try:
        out = build(dim=dim, **kwargs)
    except SearchError as exc:
        raise SearchError(exc.detail, key=f"{prefix}.{exc.key}" if exc.key else prefix) from None
    return out
