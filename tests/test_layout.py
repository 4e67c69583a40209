"""The package layout shows the layers: imports run one way, every subpackage says what it holds.

The layers, lowest first (``mfemcontact/__init__.py`` and the READMEs name them too):

    physics < solvers < fem < problems < io < tracers < the top-level modules

A module may import from its own layer and from lower ones, never from a higher one;
``mfemcontact.errors`` and the package root (``__version__``) are below every layer.
The imports are read with ``ast`` (also those inside functions), not by importing.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mfemcontact"
LAYERS = ("physics", "solvers", "fem", "problems", "io", "tracers")
TOP = len(LAYERS)
BASE = {"mfemcontact", "mfemcontact.errors"}


def layer_of(module: str) -> int | None:
    """Rank of a dotted module name of the package (None for the base modules)."""
    if module in BASE:
        return None
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else TOP


def module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imported_modules(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every import of the package in one file, relative ones resolved."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == root.name]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.split(".")[0] == root.name:
                target = node.module
            else:
                continue
            for a in node.names:  # ``from pkg import module`` imports the module
                sub = f"{target}.{a.name}"
                is_module = (root.parent / sub.replace(".", "/")).with_suffix(".py").exists() or \
                    (root.parent / sub.replace(".", "/") / "__init__.py").exists()
                out.append((node.lineno, sub if is_module else target))
    return out


def violations(root: Path) -> list[str]:
    """Every import of a higher layer from a lower one, as 'file:line: a imports b'."""
    found = []
    for path in sorted(root.rglob("*.py")):
        here = layer_of(module_name(path, root))
        for line, target in imported_modules(path, root):
            there = layer_of(target)
            if here is not None and there is not None and there > here:
                found.append(f"{path.relative_to(root.parent)}:{line}: "
                             f"{module_name(path, root)} imports {target}")
    return found


def test_lower_layers_never_import_upper_ones():
    assert violations(PACKAGE) == []


def test_the_check_finds_an_upward_import(tmp_path):
    """The checker itself: a physics module importing the solvers is reported, the reverse is not."""
    root = tmp_path / "mfemcontact"
    for pkg in ("physics", "solvers"):
        (root / pkg).mkdir(parents=True)
        (root / pkg / "__init__.py").write_text('"""doc"""\n')
    (root / "__init__.py").write_text("")
    (root / "errors.py").write_text("")
    (root / "physics" / "law.py").write_text("from ..errors import X\n\ndef f():\n    from ..solvers import newton\n")
    (root / "solvers" / "newton.py").write_text("from ..physics.law import f\nfrom mfemcontact import errors\n")
    assert violations(root) == ["mfemcontact/physics/law.py:4: mfemcontact.physics.law imports "
                                "mfemcontact.solvers.newton"]


@pytest.mark.parametrize("package", LAYERS)
def test_every_subpackage_says_what_it_holds_and_may_import(package):
    doc = ast.get_docstring(ast.parse((PACKAGE / package / "__init__.py").read_text()))
    assert doc and "may import" in doc.lower(), package
    for path in (PACKAGE / package).glob("*.py"):
        assert ast.get_docstring(ast.parse(path.read_text())), path


def test_the_layers_are_the_folders():
    """No module is left beside the subpackages but the top layer's (runner, CLI, ...)."""
    folders = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists())
    assert folders == sorted(LAYERS)
