"""C code generation of CasADi Functions, compiled once and cached by a hash of the generated code.

The cache key is the sha256 of the C source (which embeds every model constant and the problem
structure), the compiler flags and the CasADi version, so a second run with the same model and settings
loads the shared library instead of recompiling, and any change recompiles. Libraries are written
atomically (compiled to a temporary name, then renamed), so concurrent runs never see half a file.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca

from ._errors import PlannerError

log = logging.getLogger(__name__)


def default_cache_dir(cache_dir: str | os.PathLike | None = None) -> Path:
    """``cache_dir``, else ``$TACTRL_CACHE``, else ``~/.cache/tactrl``; generated code lives under ``mpc/``."""
    root = cache_dir or os.environ.get("TACTRL_CACHE") or Path.home() / ".cache" / "tactrl"
    return Path(root).expanduser() / "mpc"


def compile_functions(functions: list[ca.Function], *, tag: str, flags: list[str],
                      cache_dir: str | os.PathLike | None = None) -> tuple[dict[str, ca.Function], dict]:
    """Generate C for ``functions`` (one library), compile it unless cached, load each as an external.

    Returns ``({name: Function}, info)`` with ``info = {"path", "cached", "compile_s", "hash"}``.
    """
    cg = ca.CodeGenerator(f"{tag}.c", {"with_header": False, "casadi_real": "double"})
    for f in functions:
        cg.add(f)
    src = cg.dump()
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        raise PlannerError("no C compiler found (set CC or install gcc) for planner.jit=true; or set "
                           "planner.jit=false", status="no_compiler")
    h = hashlib.sha256()
    h.update(src.encode())
    h.update(" ".join(flags).encode())
    h.update(ca.__version__.encode())
    h.update(cc.encode())
    digest = h.hexdigest()
    root = default_cache_dir(cache_dir)
    so = root / f"{tag}-{digest[:20]}.so"
    info = {"path": str(so), "cached": so.is_file(), "compile_s": 0.0, "hash": digest}
    if not so.is_file():
        root.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(dir=root, prefix=".build-") as tmp:
            c_file = Path(tmp) / f"{tag}.c"
            c_file.write_text(src)
            out = Path(tmp) / so.name
            cmd = [cc, *flags, "-fPIC", "-shared", str(c_file), "-o", str(out), "-lm"]
            log.info("compiling %s (%d kB of C): %s", so.name, len(src) // 1024, " ".join(cmd))
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise PlannerError(f"compiling the planner failed ({' '.join(cmd)}):\n{res.stderr[-2000:]}",
                                   status="compile_failed")
            os.replace(out, so)
        info["compile_s"] = time.perf_counter() - t0
        log.info("compiled %s in %.1f s", so.name, info["compile_s"])
    return {f.name(): ca.external(f.name(), str(so)) for f in functions}, info
