"""tactrl/hardware/README.md's fault table names every test_when_ case of the room, and only existing tests."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted((ROOT / "tests" / "hardware").glob("test_*.py")) + [ROOT / "tests" / "sensors" / "test_tracking.py"]


def test_fault_table_names_every_case_and_only_real_tests():
    readme = (ROOT / "tactrl" / "hardware" / "README.md").read_text()
    table = readme[readme.index("## Faults"):]
    named: dict[str, set[str]] = {}
    for cell in re.findall(r"`(tests/[\w/]+\.py)::(test_\w+)`(?:,\s*`::(test_\w+)`)?", table):
        named.setdefault(cell[0], set()).update(n for n in cell[1:] if n)
    for path, tests in named.items():
        defined = {n.name for n in ast.walk(ast.parse((ROOT / path).read_text())) if isinstance(n, ast.FunctionDef)}
        assert tests <= defined, f"README names tests missing from {path}: {sorted(tests - defined)}"
    for f in FILES:
        rel = str(f.relative_to(ROOT))
        cases = {n.name for n in ast.walk(ast.parse(f.read_text()))
                 if isinstance(n, ast.FunctionDef) and n.name.startswith("test_when_")}
        missing = cases - named.get(rel, set())
        assert not missing, f"fault cases of {rel} missing from the README table: {sorted(missing)}"
