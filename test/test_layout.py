"""The tree's own rules: every module of the package holds one job (at most MAX_LINES lines),
the imports keep .importlinter's contracts (the layers, no ROS in the core, no import cycle),
and the tests use the package through its public names, never the benchmarks."""

from __future__ import annotations

import ast
from pathlib import Path

from importlinter import configuration
from importlinter.application.use_cases import lint_imports

import imcic_ros
import sim_node

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("imcic_ros", "sim_node")
#: A module longer than this holds more than one job (docs/architecture.md).
MAX_LINES = 400


def _modules(*folders: str) -> list[Path]:
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py") if "__pycache__" not in p.parts)


def test_no_module_of_the_package_is_over_400_lines() -> None:
    lines = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in _modules(*PACKAGES)}
    long = {name: n for name, n in lines.items() if n > MAX_LINES}
    assert not long, f"split these along their seams: {long}"


def test_the_imports_keep_the_contracts_of_importlinter(capsys) -> None:
    """The layers point down, the core, the analysis, the wire format and the simulator's physics
    import no ROS, the bags no node, and no module of imcic_ros or sim_node is part of an import
    cycle (type hints included): the contracts of .importlinter, on the source tree."""
    for package in (imcic_ros, sim_node):
        assert Path(package.__file__).is_relative_to(ROOT), f"{package.__name__} is not this tree's: run from {ROOT}"
    configuration.configure()  # what the lint-imports command does first
    kept = lint_imports(str(ROOT / ".importlinter"), cache_dir=None, no_logo=True)
    assert kept, capsys.readouterr().out


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module, names) of every import in `path`, at any depth (function-level ones too)."""
    found: list[tuple[str, list[str]]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            found.extend((a.name, []) for a in node.names)
    return found


def test_no_test_imports_a_benchmark_or_a_private_name_of_the_package() -> None:
    bad = []
    for path in _modules("test"):
        for module, names in _imports(path):
            top = module.split(".")[0]
            if top == "bench":
                bad.append(f"{path.relative_to(ROOT)}: imports {module}")
            elif top in PACKAGES:
                parts = module.split(".") + names
                private = [p for p in parts if p.startswith("_") and not p.startswith("__")]
                if private:
                    bad.append(f"{path.relative_to(ROOT)}: {module} {', '.join(private)}")
    assert not bad, "\n".join(bad)
