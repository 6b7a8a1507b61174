"""One house without back-edges: no module imports a layer above its own (docs/contracts.md, "Layers").

Every import statement of ``glaresim`` and ``pipeline`` is read with ``ast``, including the ones inside
functions (a lazy import is still a dependency) and relative ones (resolved against the module's package).
The layer order is parsed from the fenced ``layers`` block of docs/contracts.md, so the document is the
single source of it.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONTRACTS = ROOT / "docs" / "contracts.md"
PACKAGES = ("glaresim", "pipeline")

ALLOWED: dict[tuple[str, str], str] = {
    # (importing module, imported module): why it is tolerated for now. Keep this list short; remove an
    # entry with the import it excuses.
}


def layer_order(text: str) -> list[tuple[str, list[str]]]:
    """[(layer name, [entries])], lowest first, from the ```layers block of ``text``."""
    match = re.search(r"^```layers\n(.*?)^```", text, flags=re.S | re.M)
    if match is None:
        msg = f"{CONTRACTS} has no ```layers block"
        raise AssertionError(msg)
    layers = []
    for line in match.group(1).splitlines():
        if line.strip():
            name, _, entries = line.partition(":")
            layers.append((name.strip(), entries.split()))
    return layers


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def source_files() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def _known_modules() -> set[str]:
    return {module_name(p) for p in source_files()}


def imports_of(path: Path, known: set[str]) -> list[tuple[int, str]]:
    """(line, dotted module) of every project import in the file (see :func:`imports_in`)."""
    return imports_in(path.read_text(encoding="utf-8"), module_name(path), path.name == "__init__.py", known)


def imports_in(source: str, name: str, is_package: bool, known: set[str]) -> list[tuple[int, str]]:
    """(line, dotted module) of every project import in ``source`` of module ``name``, relative ones resolved.

    ``from a import b`` names ``a.b`` when that is a module of the project, else ``a``.
    """
    package = name if is_package else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = parts[: len(parts) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                out.append((node.lineno, sub if sub in known else module))
    return [(line, m) for line, m in out if m.split(".")[0] in PACKAGES]


def layer_of(module: str, layers: list[tuple[str, list[str]]]) -> tuple[int, str] | None:
    """(index, name) of the layer of the longest entry prefixing ``module``; None when none does."""
    best = None
    for index, (name, entries) in enumerate(layers):
        for entry in entries:
            if (module == entry or module.startswith(entry + ".")) and (best is None or len(entry) > best[0]):
                best = (len(entry), index, name)
    return None if best is None else (best[1], best[2])


LAYERS = layer_order(CONTRACTS.read_text(encoding="utf-8"))


def test_the_order_parses_and_names_each_entry_once() -> None:
    entries = [e for _, es in LAYERS for e in es]
    assert len(LAYERS) >= 5
    assert len(entries) == len(set(entries)), "an entry stands in two layers"
    assert layer_of("glaresim.scene.generator", LAYERS)[1] == "scene"
    assert layer_of("glaresim", LAYERS)[1] == "core"


def test_imports_resolve_relative_function_level_and_submodules() -> None:
    known = _known_modules()
    source = ("from ..frame import Frame\nfrom . import spec\nfrom glaresim import metrics\n"
              "def f():\n    import glaresim.render.emulator\n")
    found = [m for _, m in imports_in(source, "glaresim.scene.generator", False, known)]
    assert found == ["glaresim.frame", "glaresim.scene.spec", "glaresim.metrics", "glaresim.render.emulator"]
    assert [m for _, m in imports_in("from . import generator\n", "glaresim.scene", True, known)] == [
        "glaresim.scene.generator"]


def test_every_module_has_a_layer() -> None:
    missing = [module_name(p) for p in source_files() if layer_of(module_name(p), LAYERS) is None]
    assert not missing, f"modules in no layer of {CONTRACTS.name} (add them to the ```layers block): {missing}"


def test_no_import_goes_up_a_layer() -> None:
    known = _known_modules()
    problems = []
    used = set()
    for path in source_files():
        importer = module_name(path)
        own = layer_of(importer, LAYERS)
        if own is None:
            continue
        for line, imported in imports_of(path, known):
            target = layer_of(imported, LAYERS)
            if target is None or target[0] <= own[0]:
                continue
            if (importer, imported) in ALLOWED:
                used.add((importer, imported))
                continue
            problems.append(f"{path.relative_to(ROOT)}:{line}: {importer} (layer {own[1]!r}) imports {imported} "
                            f"(layer {target[1]!r}, above it)")
    problems = list(dict.fromkeys(problems))  # one line per (file, line, module)
    assert not problems, "imports against the layer order of docs/contracts.md:\n" + "\n".join(problems)
    stale = sorted(set(ALLOWED) - used)
    assert not stale, f"allow-list entries that no longer excuse an import (remove them): {stale}"


@pytest.mark.parametrize("source", ["from glaresim.render.emulator import emulate\n", "import glaresim.cli\n"])
def test_an_upward_import_is_reported(tmp_path: Path, source: str, monkeypatch: pytest.MonkeyPatch) -> None:
    fake = ROOT / "glaresim" / "scene" / "_layering_probe.py"
    monkeypatch.setattr("test_layering.source_files", lambda: [fake])
    monkeypatch.setattr("test_layering.module_name", lambda p: "glaresim.scene._layering_probe")
    real_read = Path.read_text
    monkeypatch.setattr(Path, "read_text", lambda self, *a, **k: source if self == fake else real_read(self, *a, **k))
    with pytest.raises(AssertionError, match=r"glaresim\.scene\._layering_probe \(layer 'scene'\) imports glaresim\."):
        test_no_import_goes_up_a_layer()
