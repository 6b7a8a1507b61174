"""The counting rule of issue 44's error census: which ``raise`` statements raise a bare ``ValueError``.

A raise is counted by the class it names, read with ``ast`` (so strings and comments never count):
``raise ValueError(...)``, ``raise ValueError`` and ``raise builtins.ValueError(...)`` are bare ValueErrors;
``raise ConfigError(...)`` (or ``errors.ConfigError``, any name in ``glaresim.errors.__all__``) is a raise
of the error root's classes. Re-raises (``raise`` alone, ``raise err``) name no class and are not counted.

Run it as ``python tests/error_census.py [ROOT]`` for the totals and the bare raises' locations.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT_CLASSES = frozenset({"GlaresimError", "ConfigError", "SceneError", "RenderError", "ReaderError",
                          "DatasetError", "ModelError"})
PACKAGES = ("glaresim", "pipeline")


def raised_class(node: ast.Raise) -> str | None:
    """The class name a raise statement names (``ValueError`` for ``raise ValueError(...)``), else None."""
    exc = node.exc
    if isinstance(exc, ast.Call):
        exc = exc.func
    if isinstance(exc, ast.Name):
        return exc.id
    if isinstance(exc, ast.Attribute):
        return exc.attr
    return None


def census_of(source: str, name: str = "<source>") -> dict[str, list[int]]:
    """{'ValueError': [lines], 'root': [lines]} of the raises in ``source``."""
    out: dict[str, list[int]] = {"ValueError": [], "root": []}
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Raise):
            cls = raised_class(node)
            if cls == "ValueError":
                out["ValueError"].append(node.lineno)
            elif cls in ROOT_CLASSES:
                out["root"].append(node.lineno)
    return {k: sorted(v) for k, v in out.items()}


def census(root: Path) -> dict[str, dict[str, list[int]]]:
    """{file relative to ``root``: census_of(file)} over the ``.py`` files of glaresim/ and pipeline/."""
    files = sorted(p for pkg in PACKAGES for p in (root / pkg).rglob("*.py"))
    return {str(p.relative_to(root)): census_of(p.read_text(encoding="utf-8"), str(p)) for p in files}


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1]
    found = census(root)
    bare = sum(len(c["ValueError"]) for c in found.values())
    rooted = sum(len(c["root"]) for c in found.values())
    for path, counts in found.items():
        for line in counts["ValueError"]:
            print(f"{path}:{line}: raise ValueError")
    print(f"bare ValueError raises: {bare}; raises of the error root's classes: {rooted}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
