"""The error census of issue 44 (tests/error_census.py): its counting rule, and the bare ValueErrors left.

The rule is checked on source text whose answer is counted by hand. In the packages whose user-facing
ValueErrors were converted, every bare ``raise ValueError`` left must be listed in ``error_census.LEFT`` with
why (an internal invariant, or wrapped by the caller a user's file reaches); a new one fails here until it
raises an error root's class or is listed, and an entry that excuses nothing fails too.
"""

from __future__ import annotations

from pathlib import Path

import error_census
from error_census import LEFT, NOT_IN_SCOPE, bare_value_errors_by_function, census, census_of

ROOT = Path(__file__).resolve().parents[1]

SOURCE = '''
import builtins
from glaresim import errors
from glaresim.errors import ConfigError

msg = "raise ValueError(msg) in a string is not a raise"


def f(x):
    if x == 1:
        raise ValueError("one")           # 11: bare
    if x == 2:
        raise ValueError                  # 13: bare, no call
    if x == 3:
        raise builtins.ValueError("b")    # 15: bare, by attribute
    if x == 4:
        raise ConfigError("c", key="x")   # 17: root class
    if x == 5:
        raise errors.ReaderError("r")     # 19: root class, by attribute
    try:
        pass
    except ValueError as err:
        raise                             # a re-raise names no class
        raise err                         # nor does raising a variable
    raise TypeError("t")                  # another class: not counted


class C:
    def m(self):
        def inner():
            raise ValueError("inner")     # 31: bare, in C.m.inner
        raise GlaresimError("g")          # 32: root class
'''


def test_the_counting_rule_on_hand_counted_source() -> None:
    assert census_of(SOURCE) == {"ValueError": [11, 13, 15, 31], "root": [17, 19, 32]}
    assert bare_value_errors_by_function(SOURCE) == {"f": [11, 13, 15], "C.m.inner": [31]}


def test_census_walks_glaresim_and_pipeline(tmp_path: Path) -> None:
    for rel, text in {"glaresim/a.py": "raise ValueError('x')\n", "pipeline/b.py": "raise ConfigError('y')\n",
                      "other/c.py": "raise ValueError('not counted')\n"}.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    assert census(tmp_path) == {"glaresim/a.py": {"ValueError": [1], "root": []},
                                "pipeline/b.py": {"ValueError": [], "root": [1]}}


def _left_problems(root: Path, left: dict[str, dict[str, str]]) -> list[str]:
    problems = []
    found: dict[str, dict[str, list[int]]] = {}
    for path in sorted(p for pkg in error_census.PACKAGES for p in (root / pkg).rglob("*.py")):
        rel = str(path.relative_to(root))
        if rel.startswith(NOT_IN_SCOPE):
            continue
        found[rel] = bare_value_errors_by_function(path.read_text(encoding="utf-8"), rel)
        for function, lines in found[rel].items():
            if function not in left.get(rel, {}):
                problems.append(f"{rel}:{lines[0]}: bare ValueError in {function} (user-facing: raise a "
                                f"glaresim.errors class with path/key/frame; internal: list it in error_census.LEFT)")
    for rel, functions in left.items():
        problems += [f"error_census.LEFT[{rel!r}][{fn!r}] excuses no bare ValueError (remove it)"
                     for fn in functions if fn not in found.get(rel, {})]
    return problems


def test_every_bare_value_error_left_is_listed_with_why() -> None:
    problems = _left_problems(ROOT, LEFT)
    assert not problems, "\n".join(problems)


def test_a_new_bare_value_error_and_a_stale_entry_fail(tmp_path: Path) -> None:
    (tmp_path / "glaresim").mkdir()
    (tmp_path / "glaresim" / "x.py").write_text("def load(path):\n    raise ValueError(path)\n")
    (tmp_path / "glaresim" / "costmap").mkdir()
    (tmp_path / "glaresim" / "costmap" / "y.py").write_text("raise ValueError('not in scope')\n")
    assert _left_problems(tmp_path, {}) == [
        "glaresim/x.py:2: bare ValueError in load (user-facing: raise a glaresim.errors class with path/key/frame; "
        "internal: list it in error_census.LEFT)"]
    assert _left_problems(tmp_path, {"glaresim/x.py": {"load": "why", "gone": "why"}}) == [
        "error_census.LEFT['glaresim/x.py']['gone'] excuses no bare ValueError (remove it)"]
