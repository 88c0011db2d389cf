"""The package's layout: each module says its one job, and no module imports one above it."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "gpdm"

#: every module, from the bottom (imports nothing of gpdm) to the top (the command);
#: ``mocap`` stands for the whole subpackage, which imports only ``errors`` from outside it
LAYERS = (
    "version",
    "errors",
    "interrupts",
    "runtime",
    "atomic",
    "progress",
    "kernels",
    "linalg",
    "priors",
    "sparse",
    "validate",
    "settings",
    "init",
    "objective",
    "predict",
    "state",
    "optimize",
    "two_stage",
    "fit",
    "infer",
    "sample",
    "scores",
    "choice",
    "mocap",
    "io",
    "model",
    "report",
    "files",
    "datasets",
    "plots",
    "search",
    "cli",
    "__init__",
)


def _modules() -> dict[str, Path]:
    out = {p.stem: p for p in PACKAGE.glob("*.py")}
    out.update({f"mocap.{p.stem}": p for p in (PACKAGE / "mocap").glob("*.py")})
    return out


def _layer(name: str) -> str:
    return "mocap" if name.startswith("mocap") else name


def _imports(name: str, path: Path) -> set[str]:
    """The gpdm modules that module ``name`` imports (at any depth of its code)."""
    package = name.split(".")[:-1]  # [] for gpdm.x, ["mocap"] for gpdm.mocap.x
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
            if node.module:
                found.add(".".join([*base, node.module]))
            else:  # from . import a, b
                found.update(".".join([*base, alias.name]) for alias in node.names)
        elif isinstance(node, ast.ImportFrom | ast.Import):
            names = (
                [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            )
            found.update(n[len("gpdm.") :] for n in names if n and n.startswith("gpdm."))
    return {m for m in found if m}


def test_every_module_is_in_the_layer_list():
    assert {_layer(n) for n in _modules()} == set(LAYERS)


@pytest.mark.parametrize("name", sorted(_modules()))
def test_no_module_imports_one_above_it(name):
    path = _modules()[name]
    own = LAYERS.index(_layer(name))
    for imported in _imports(name, path):
        layer = _layer(imported.split(".")[0])
        if layer == "mocap" and _layer(name) == "mocap":
            continue  # inside the subpackage
        assert LAYERS.index(layer) < own, f"{name} imports {imported}"


@pytest.mark.parametrize("name", sorted(_modules()))
def test_every_module_opens_with_a_line_saying_its_job(name):
    doc = ast.get_docstring(ast.parse(_modules()[name].read_text(encoding="utf-8")))
    assert doc, f"{name} has no module docstring"
    first = doc.splitlines()[0]
    assert 20 < len(first) <= 100 and first.endswith((".", ")")), first


def test_import_gpdm_leaves_blackjax_and_matplotlib_alone():
    code = "import sys, gpdm; print('blackjax' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
