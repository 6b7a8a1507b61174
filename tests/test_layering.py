"""One house without back-edges: no module imports a layer above its own (docs/contracts.md, "Layers").

Every import of ``glaresim`` and ``pipeline`` is read with ``ast``, including the ones inside functions (a
lazy import is still a dependency), relative ones (resolved against the module's package) and the ones
written as strings where the string is a literal: ``importlib.import_module("...")``, ``__import__("...")``
and the module names of a package's lazy ``__getattr__`` mapping (a module-level dict of literal strings
in a module that defines ``__getattr__``). The layer order is parsed from the fenced ``layers`` block of
docs/contracts.md, and the pairs of parts that must never import each other from its ``forbidden`` block,
so the document is the single source of both.

The rule for entries: an entry names a module, or a package and every module inside it; a module belongs
to the longest entry that covers it. A package that other entries subdivide (the root ``glaresim``) is
split: its entry covers its ``__init__.py`` alone, so a module inside it that no deeper entry names is in
no layer, and fails.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONTRACTS = ROOT / "docs" / "contracts.md"
PACKAGES = ("glaresim", "pipeline")

ALLOWED: dict[tuple[str, str], str] = {
    # (importing module, imported module): why it is tolerated. Keep this list short; remove an entry with
    # the import it excuses. A forbidden pair cannot be excused here.
    ("glaresim", "glaresim.render.emulator"): "the root's lazy attributes glaresim.emulate / Emulator / "
    "EmulatorConfig (docs/contracts.md: the emulator is a lazy attribute, imported on first access only)",
}

Layers = list[tuple[str, list[str]]]


@dataclass(frozen=True)
class Import:
    """One project import found in a module's source."""

    line: int
    module: str
    how: str  # 'import', 'from', 'import_module', '__import__' or 'lazy __getattr__'
    on_import: bool = True  # runs when the module is imported (not inside a function; not a lazy attribute)


def fenced_block(text: str, tag: str) -> str:
    """The body of the fenced block opened by ```tag in ``text``."""
    match = re.search(rf"^```{tag}\n(.*?)^```", text, flags=re.S | re.M)
    if match is None:
        msg = f"{CONTRACTS} has no ```{tag} block"
        raise AssertionError(msg)
    return match.group(1)


def layer_order(text: str) -> Layers:
    """[(layer name, [entries])], lowest first, from the ```layers block of ``text``."""
    layers = []
    for line in fenced_block(text, "layers").splitlines():
        if line.strip():
            name, _, entries = line.partition(":")
            layers.append((name.strip(), entries.split()))
    return layers


def forbidden_pairs(text: str) -> list[tuple[str, str, str]]:
    """[(importer entry, imported entry, why)] from the ```forbidden block: lines ``a -> b: why``."""
    pairs = []
    for line in fenced_block(text, "forbidden").splitlines():
        if not line.strip():
            continue
        edge, _, why = line.partition(":")
        a, arrow, b = edge.partition("->")
        if not arrow or not a.strip() or not b.strip() or not why.strip():
            msg = f"{CONTRACTS} ```forbidden line {line!r} is not 'a -> b: why'"
            raise AssertionError(msg)
        pairs.append((a.strip(), b.strip(), why.strip()))
    return pairs


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def source_files(root: Path = ROOT) -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (root / pkg).rglob("*.py"))


def _known_modules() -> set[str]:
    return {module_name(p) for p in source_files()}


def _literal(node: ast.expr | None) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _string_import(call: ast.Call) -> tuple[str, str] | None:
    """('import_module' | '__import__', literal module) of a literal string import call, else None."""
    func = call.func
    name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None
    if name not in ("import_module", "__import__") or not call.args:
        return None
    module = _literal(call.args[0])
    return None if module is None else (name, module)


def _lazy_mapping(tree: ast.Module) -> list[tuple[int, str]]:
    """(line, string) of the literal strings in module-level dicts, when the module defines ``__getattr__``."""
    if not any(isinstance(n, ast.FunctionDef) and n.name == "__getattr__" for n in tree.body):
        return []
    out = []
    for node in tree.body:
        value = node.value if isinstance(node, (ast.Assign, ast.AnnAssign)) else None
        if isinstance(value, ast.Dict):
            out += [(n.lineno, s) for n in value.keys + value.values if n is not None and (s := _literal(n))]
    return out


def imports_in(source: str, name: str, is_package: bool, known: set[str]) -> list[Import]:
    """Every project import in ``source`` of module ``name``, relative ones resolved.

    ``from a import b`` names ``a.b`` when that is a module of the project, else ``a``. String imports count
    where their module is a literal; a relative one (``import_module(".x", __package__)``) is resolved
    against the module's package.
    """
    package = name if is_package else name.rpartition(".")[0]

    def absolute(module: str, level: int) -> str:
        if not level:
            return module
        parts = package.split(".")
        return ".".join(parts[: len(parts) - level + 1] + ([module] if module else []))

    tree = ast.parse(source, name)
    in_function = {id(inner) for node in ast.walk(tree) if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                                              ast.Lambda))
                   for inner in ast.walk(node) if inner is not node}
    out = []
    for node in ast.walk(tree):
        now = id(node) not in in_function
        if isinstance(node, ast.Import):
            out += [Import(node.lineno, alias.name, "import", now) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = absolute(node.module or "", node.level)
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                out.append(Import(node.lineno, sub if sub in known else module, "from", now))
        elif isinstance(node, ast.Call) and (found := _string_import(node)):
            how, module = found
            level = len(module) - len(module.lstrip("."))
            out.append(Import(node.lineno, absolute(module.lstrip("."), level), how, now))
    for line, module in _lazy_mapping(tree):
        if module.split(".")[0] in PACKAGES and module in known:
            out.append(Import(line, module, "lazy __getattr__", False))
    return [i for i in out if i.module.split(".")[0] in PACKAGES]


def imports_of(path: Path, known: set[str], root: Path = ROOT) -> list[Import]:
    """Every project import in the file (see :func:`imports_in`)."""
    return imports_in(path.read_text(encoding="utf-8"), module_name(path, root), path.name == "__init__.py", known)


def _covers(entry: str, module: str, entries: list[str]) -> bool:
    if module == entry:
        return True
    split = any(other.startswith(entry + ".") for other in entries)
    return not split and module.startswith(entry + ".")


def layer_of(module: str, layers: Layers) -> tuple[int, str] | None:
    """(index, name) of the layer of the longest entry covering ``module``; None when none does."""
    entries = [e for _, es in layers for e in es]
    best = None
    for index, (name, layer_entries) in enumerate(layers):
        for entry in layer_entries:
            if _covers(entry, module, entries) and (best is None or len(entry) > best[0]):
                best = (len(entry), index, name)
    return None if best is None else (best[1], best[2])


def _in_part(module: str, entry: str) -> bool:
    return module == entry or module.startswith(entry + ".")


def _import_chain(start: str, part: str, graph: dict[str, list[Import]]) -> list[str] | None:
    """The modules that importing ``start`` runs, from ``start`` to the first one inside ``part``; None if none.

    Follows what runs on import: module-level imports (not those inside functions, nor lazy attributes) and
    the parent packages Python imports first.
    """
    def parents(module: str) -> list[str]:
        parts = module.split(".")
        return [".".join(parts[:k]) for k in range(1, len(parts))]

    queue = [[m] for m in [start, *parents(start)] if m in graph]
    seen = {path[0] for path in queue}
    while queue:
        path = queue.pop(0)
        if _in_part(path[-1], part):
            return path
        for nxt in [m for i in graph[path[-1]] if i.on_import for m in [i.module, *parents(i.module)]]:
            if nxt in graph and nxt not in seen:
                seen.add(nxt)
                queue.append([*path, nxt])
    return None


def layering_problems(root: Path, layers: Layers, forbidden: list[tuple[str, str, str]],
                      allowed: dict[tuple[str, str], str]) -> list[str]:
    """Every breach of the order and of the forbidden pairs in the project at ``root``, as lines.

    A module in no layer, an entry that names no module, an import up a layer (unless ``allowed``), an
    import between a forbidden pair (never allowed; also when the imported module, on import, imports the
    forbidden part itself) and an allow-list entry that excuses nothing.
    """
    files = source_files(root)
    names = [module_name(p, root) for p in files]
    known = set(names)
    problems = [f"{name}: in no layer of the ```layers block (place it there; a package's entry covers its "
                f"modules unless deeper entries split it)" for name in names if layer_of(name, layers) is None]
    entries = [e for _, es in layers for e in es]
    problems += [f"layers entry {e!r} names no module of the project" for e in entries
                 if not any(_in_part(n, e) for n in known)]
    problems += [f"forbidden entry {e!r} names no module of the project" for pair in forbidden for e in pair[:2]
                 if not any(_in_part(n, e) for n in known)]
    used = set()
    graph = {importer: imports_of(path, known, root) for path, importer in zip(files, names, strict=True)}
    for path, importer in zip(files, names, strict=True):
        own = layer_of(importer, layers)
        where = f"{path.relative_to(root)}"
        for imp in graph[importer]:
            line = f"{where}:{imp.line}: {importer} imports {imp.module} ({imp.how})"
            for a, b, why in forbidden:
                if not _in_part(importer, a) or _in_part(imp.module, a):
                    continue
                if _in_part(imp.module, b):
                    problems.append(f"{line}: forbidden pair {a} -> {b} ({why})")
                elif chain := _import_chain(imp.module, b, graph):
                    problems.append(f"{line}: forbidden pair {a} -> {b} ({why}): importing {imp.module} runs "
                                    f"{' -> '.join(chain)}")
            target = layer_of(imp.module, layers)
            if own is None or target is None or target[0] <= own[0]:
                continue
            if (importer, imp.module) in allowed:
                used.add((importer, imp.module))
                continue
            problems.append(f"{line}: layer {own[1]!r} imports layer {target[1]!r}, above it")
    stale = sorted(set(allowed) - used)
    problems += [f"allow-list entry {pair} no longer excuses an import (remove it)" for pair in stale]
    return list(dict.fromkeys(problems))  # one line per (file, line, module, problem)


TEXT = CONTRACTS.read_text(encoding="utf-8")
LAYERS = layer_order(TEXT)
FORBIDDEN = forbidden_pairs(TEXT)


def test_the_order_parses_and_names_each_entry_once() -> None:
    entries = [e for _, es in LAYERS for e in es]
    assert len(LAYERS) >= 5
    assert len(entries) == len(set(entries)), "an entry stands in two layers"
    assert layer_of("glaresim.scene.generator", LAYERS)[1] == "scene"
    assert layer_of("glaresim", LAYERS)[1] == "core"
    assert layer_of("glaresim.allocator", LAYERS)[1] == "core"
    # the root is split: a top-level module nobody listed is in no layer (it used to fall into core)
    assert layer_of("glaresim.unlisted_module", LAYERS) is None
    assert layer_of("pipeline.unlisted_module", LAYERS)[1] == "app"  # pipeline is not split


def test_the_forbidden_pairs_are_written_down() -> None:
    pairs = {(a, b) for a, b, _ in FORBIDDEN}
    assert {("glaresim.drm", "glaresim.render"), ("glaresim.real", "glaresim.render")} <= pairs


def test_imports_resolve_relative_function_level_and_submodules() -> None:
    known = _known_modules()
    source = ("from ..frame import Frame\nfrom . import spec\nfrom glaresim import metrics\n"
              "def f():\n    import glaresim.render.emulator\n")
    found = [i.module for i in imports_in(source, "glaresim.scene.generator", False, known)]
    assert found == ["glaresim.frame", "glaresim.scene.spec", "glaresim.metrics", "glaresim.render.emulator"]
    assert [i.module for i in imports_in("from . import generator\n", "glaresim.scene", True, known)] == [
        "glaresim.scene.generator"]


def test_string_imports_resolve_where_literal() -> None:
    known = _known_modules()
    source = ("import importlib\nfrom importlib import import_module\nname = 'glaresim.cli'\n"
              "def f():\n    importlib.import_module('glaresim.render')\n    import_module('.spec', __package__)\n"
              "    __import__('glaresim.drm')\n    importlib.import_module(name)\n"
              "    importlib.import_module('numpy')\n")
    found = [(i.line, i.module, i.how) for i in imports_in(source, "glaresim.scene.generator", False, known)]
    assert found == [(5, "glaresim.render", "import_module"), (6, "glaresim.scene.spec", "import_module"),
                     (7, "glaresim.drm", "__import__")]  # a name held in a variable cannot be resolved


def test_a_lazy_getattr_mapping_counts_as_imports() -> None:
    known = _known_modules()
    source = ("_LAZY = {'emulate': 'glaresim.render.emulator', 'x': 'not a module'}\n"
              "def __getattr__(name):\n    import importlib\n"
              "    return getattr(importlib.import_module(_LAZY[name]), name)\n")
    found = [(i.line, i.module, i.how) for i in imports_in(source, "glaresim", True, known)]
    assert found == [(1, "glaresim.render.emulator", "lazy __getattr__")]
    # the same dict in a module without __getattr__ is data, not an import
    assert imports_in(source.split("def ")[0], "glaresim", True, known) == []
    # the real root package's mapping is seen (and is the one allowed back-edge)
    root_imports = imports_of(ROOT / "glaresim" / "__init__.py", known)
    assert ("glaresim.render.emulator", "lazy __getattr__") in {(i.module, i.how) for i in root_imports}


def test_the_project_keeps_the_order_and_the_forbidden_pairs() -> None:
    problems = layering_problems(ROOT, LAYERS, FORBIDDEN, ALLOWED)
    assert not problems, "imports against docs/contracts.md (```layers, ```forbidden):\n" + "\n".join(problems)


# --------------------------------------------------------------------- the checker fails on planted breaches

PLANT_LAYERS = [("core", ["glaresim", "glaresim.errors"]), ("render", ["glaresim.render"]),
                ("data", ["glaresim.jobs"]), ("drm", ["glaresim.drm"]), ("app", ["glaresim.cli", "pipeline"])]
PLANT_FORBIDDEN = [("glaresim.drm", "glaresim.render", "DRM runs without Mitsuba")]


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    base = {"glaresim/__init__.py": "", "glaresim/errors.py": "", "glaresim/render/__init__.py": "",
            "glaresim/render/emulator.py": "from glaresim.errors import x\n", "glaresim/drm/__init__.py": "",
            "glaresim/drm/infer.py": "from ..errors import y\n", "glaresim/cli.py": "import glaresim.drm.infer\n",
            "glaresim/jobs/__init__.py": "def render():\n    from glaresim.render import emulator\n",
            "pipeline/__init__.py": ""}
    for rel, text in {**base, **files}.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text, encoding="utf-8")
    return tmp_path


def test_a_clean_planted_tree_passes(tmp_path: Path) -> None:
    # drm may import a module whose functions import render: importing it does not run them
    root = _plant(tmp_path, {"glaresim/drm/infer.py": "import glaresim.jobs\n"})
    assert layering_problems(root, PLANT_LAYERS, PLANT_FORBIDDEN, {}) == []


@pytest.mark.parametrize(("files", "expected"), [
    pytest.param({"glaresim/allocator.py": ""},
                 r"^glaresim\.allocator: in no layer of the ```layers block", id="unlisted module"),
    pytest.param({"glaresim/errors.py": "def f():\n    from glaresim.render import emulator\n"},
                 r"^glaresim/errors\.py:2: glaresim\.errors imports glaresim\.render\.emulator \(from\): "
                 r"layer 'core' imports layer 'render', above it$", id="back-edge"),
    pytest.param({"glaresim/render/emulator.py": "import importlib\nm = importlib.import_module('glaresim.cli')\n"},
                 r"^glaresim/render/emulator\.py:2: glaresim\.render\.emulator imports glaresim\.cli "
                 r"\(import_module\): layer 'render' imports layer 'app', above it$", id="string import back-edge"),
    pytest.param({"glaresim/__init__.py": "_LAZY = {'main': 'glaresim.cli'}\ndef __getattr__(n):\n    pass\n"},
                 r"^glaresim/__init__\.py:1: glaresim imports glaresim\.cli \(lazy __getattr__\): layer 'core'",
                 id="lazy getattr back-edge"),
    pytest.param({"glaresim/drm/infer.py": "from glaresim.render.emulator import emulate\n"},
                 r"^glaresim/drm/infer\.py:1: glaresim\.drm\.infer imports glaresim\.render\.emulator \(from\): "
                 r"forbidden pair glaresim\.drm -> glaresim\.render \(DRM runs without Mitsuba\)$",
                 id="forbidden pair"),
    pytest.param({"glaresim/jobs/__init__.py": "from glaresim.render.emulator import emulate\n",
                  "glaresim/drm/infer.py": "def f():\n    from glaresim import jobs\n"},
                 r"^glaresim/drm/infer\.py:2: glaresim\.drm\.infer imports glaresim\.jobs \(from\): forbidden pair "
                 r"glaresim\.drm -> glaresim\.render \(DRM runs without Mitsuba\): importing glaresim\.jobs runs "
                 r"glaresim\.jobs -> glaresim\.render\.emulator$", id="forbidden pair through a module"),
])
def test_a_planted_breach_is_reported(tmp_path: Path, files: dict[str, str], expected: str) -> None:
    root = _plant(tmp_path, files)
    problems = layering_problems(root, PLANT_LAYERS, PLANT_FORBIDDEN, {})
    assert len(problems) == 1, problems
    assert re.search(expected, problems[0]), problems[0]


def test_a_forbidden_pair_cannot_be_allowed_and_stale_entries_fail(tmp_path: Path) -> None:
    root = _plant(tmp_path, {"glaresim/drm/infer.py": "import glaresim.render\n"})
    allowed = {("glaresim.drm.infer", "glaresim.render"): "no", ("glaresim.cli", "glaresim.errors"): "stale"}
    problems = layering_problems(root, PLANT_LAYERS, PLANT_FORBIDDEN, allowed)
    assert any("forbidden pair glaresim.drm -> glaresim.render" in p for p in problems), problems
    assert any("('glaresim.cli', 'glaresim.errors') no longer excuses an import" in p for p in problems), problems
    problems = layering_problems(root, [*PLANT_LAYERS, ("extra", ["glaresim.gone"])], [], {})
    assert "layers entry 'glaresim.gone' names no module of the project" in problems
