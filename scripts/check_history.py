"""Count history markers (attempt, round and issue numbers, dates) in the README, every ``--help`` and the
package's docstrings, which should carry none (history goes to CHANGELOG.md and commit bodies).

    python scripts/check_history.py          # prints each hit, then the counts; exit 1 if any

Needs the package installed with its extras (every verb's --help runs).
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_FOLDERS = ("snaketrack", "hardware", "calibration", "sim", "train", "deploy")
MARKERS = {
    "attempt N": re.compile(r"\battempts?\s+[0-9]", re.I),
    "round N": re.compile(r"\brounds?\s+[0-9]", re.I),
    "issue N": re.compile(r"\bissues?\s+#?[0-9]", re.I),
    "date": re.compile(r"\b20[0-9]{2}-[01][0-9]-[0-3][0-9]\b"),
}


def docstrings(path: Path) -> list[tuple[int, str]]:
    """(line, text) of the module's, every class's and every function's docstring, and of every string
    that documents an assignment (a bare string right after it, as dataclass fields are documented)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                found.append((getattr(node, "lineno", 1), doc))
            body = node.body
            for before, after in zip(body, body[1:], strict=False):
                if isinstance(before, (ast.Assign, ast.AnnAssign)) and isinstance(after, ast.Expr):
                    if isinstance(after.value, ast.Constant) and isinstance(after.value.value, str):
                        found.append((after.lineno, after.value.value))
    return found


def hits(text: str) -> list[str]:
    return [f"{name}: {m.group(0)!r}" for name, rx in MARKERS.items() for m in rx.finditer(text)]


def main() -> int:
    counts = {"README.md": 0, "--help": 0, "docstrings": 0}
    for h in hits((ROOT / "README.md").read_text(encoding="utf-8")):
        print(f"README.md: {h}")
        counts["README.md"] += 1
    from snaketrack import cli

    for verb in cli.COMMANDS:
        out = subprocess.run([sys.executable, "-m", "snaketrack.cli", verb, "--help"], capture_output=True,
                             text=True, timeout=120, cwd=ROOT).stdout  # fmt: skip
        for h in hits(out):
            print(f"snaketrack {verb} --help: {h}")
            counts["--help"] += 1
    for folder in PACKAGE_FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for line, doc in docstrings(path):
                for h in hits(doc):
                    print(f"{path.relative_to(ROOT)}:{line}: {h}")
                    counts["docstrings"] += 1
    print("counts:", ", ".join(f"{k} {v}" for k, v in counts.items()))
    return 1 if any(counts.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
