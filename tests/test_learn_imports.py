"""Layering rule: the learning side (obsstudy.learn) uses the model catalogue and nothing else of physics.

Every module of ``src/obsstudy/learn`` is parsed (``ast``, imports at any
depth, relative imports resolved); an import of ``obsstudy.physics`` or of
any of its modules other than ``obsstudy.physics.models`` breaks the rule.
"""

import ast

import pytest

from conftest import ROOT

LEARN = ROOT / "src" / "obsstudy" / "learn"
ALLOWED = {"obsstudy.physics.models"}


def _imported_modules(source: str, package: str) -> set[str]:
    """Absolute names of the modules (or, for ``from P import n``, P.n) a module imports."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = parts[: len(parts) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out |= (
                {f"{mod}.{a.name}" for a in node.names} if mod in ("obsstudy", "obsstudy.physics") else {mod}
            )
    return out


def _violations(names) -> list[str]:
    return sorted(
        n
        for n in names
        if (n == "obsstudy.physics" or n.startswith("obsstudy.physics.")) and n not in ALLOWED
    )


def test_rule_checker_catches_physics_imports():
    src = (
        "from ..physics import models as M\n"
        "from ..physics.linearity import flag_jumps\n"
        "from .. import physics\n"
        "def f():\n"
        "    from ..physics import sweep, models\n"
        "    import obsstudy.physics.hb\n"
    )
    got = _violations(_imported_modules(src, "obsstudy.learn"))
    assert got == [
        "obsstudy.physics",
        "obsstudy.physics.hb",
        "obsstudy.physics.linearity",
        "obsstudy.physics.sweep",
    ]
    assert _imported_modules("from . import features as fx\n", "obsstudy.learn") == {"obsstudy.learn"}


@pytest.mark.parametrize("path", sorted(LEARN.glob("*.py")), ids=lambda p: p.name)
def test_learn_imports_only_the_model_catalogue_of_physics(path):
    names = _imported_modules(path.read_text(encoding="utf-8"), "obsstudy.learn")
    assert _violations(names) == [], f"{path.name} imports physics beyond physics.models"


def test_every_learn_module_is_checked():
    assert {p.stem for p in LEARN.glob("*.py")} >= {"features", "classify", "observability", "measured"}
