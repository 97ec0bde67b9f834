"""The package rules, read from the source with ``ast`` (no import runs).

- The runtime (``glintmarkers``) never imports the designer (``glintdesign``).
- The detector (``glintmarkers.pipeline``) never imports the renderer, the evaluation or the CLI:
  it must run on a small computer beside the glasses with nothing but the runtime's dependencies.
- The renderer (``glintmarkers.sim``) never imports the detector: it is the tests' independent
  oracle, so it must not share the code it checks.
- The shared model (layouts, libraries, formats, frames, units, optics, files) imports no stage.
- Heavy libraries are imported only where they are needed, and inside functions wherever a
  light command could reach the module (``--help`` stays fast).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: (module prefix that imports, module prefixes it may not import, why)
RULES = (
    ("glintmarkers", ("glintdesign",), "the runtime never imports the designer"),
    (
        "glintmarkers.pipeline",
        ("glintmarkers.sim", "glintmarkers.evaluation", "glintmarkers.commands", "glintmarkers.cli", "glintmarkers.cli_support"),
        "the detector never needs the renderer, the evaluation or the CLI",
    ),
    (
        "glintmarkers.sim",
        ("glintmarkers.pipeline", "glintmarkers.evaluation", "glintmarkers.commands", "glintmarkers.cli"),
        "the renderer is an independent oracle of the detector",
    ),
    *(
        (
            f"glintmarkers.{core}",
            ("glintmarkers.pipeline", "glintmarkers.sim", "glintmarkers.evaluation", "glintmarkers.commands", "glintmarkers.cli"),
            "the shared model imports no stage",
        )
        for core in ("layout", "library", "formats", "frames", "units", "optics", "errors", "fileio", "bundled", "glint_model")
    ),
)

#: Heavy libraries: the only module prefixes that may import them, and whether at module level.
HEAVY = {
    "build123d": ("glintdesign.housing",),
    "OCP": ("glintdesign.housing",),
    "trimesh": ("glintdesign.housing",),
    "reportlab": ("glintdesign.export", "glintdesign.housing"),
    "ezdxf": ("glintdesign.export",),
    "matplotlib": ("glintmarkers.evaluation",),
}
#: Modules a light command imports (``--help``, ``templates``, ``show``): no heavy import at their top level.
LIGHT = (
    "glintmarkers.cli",
    "glintdesign.cli",
    "glintmarkers.commands",
    "glintdesign.commands",
    "glintmarkers.__init__",
    "glintdesign.__init__",
)


@dataclass(frozen=True)
class Import:
    module: str  # the importing module, dotted
    target: str  # what it imports, dotted
    line: int
    top_level: bool  # at module level (runs on import), not inside a function


def module_name(root: Path, path: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(root: Path, path: Path) -> list[Import]:
    """Every import statement of one file, with relative imports resolved."""
    name = module_name(root, path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[Import] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = top and not isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            if isinstance(child, ast.Import):
                found.extend(Import(name, alias.name, child.lineno, top) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                found.extend(
                    Import(name, f"{base}.{alias.name}" if alias.name != "*" else base, child.lineno, top)
                    for alias in child.names
                )
                found.append(Import(name, base, child.lineno, top))
            visit(child, inner)

    visit(tree, True)
    return found


def within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def violations(root: Path) -> list[str]:
    """Every broken rule under ``root`` (a folder holding the ``glintmarkers``/``glintdesign`` packages)."""
    out = []
    for top in ("glintmarkers", "glintdesign"):
        for path in sorted((root / top).rglob("*.py")) if (root / top).is_dir() else ():
            for imp in imports_of(root, path):
                where = f"{path.relative_to(root)}:{imp.line}: {imp.module} imports {imp.target}"
                for importer, forbidden, why in RULES:
                    if within(imp.module, importer) and any(within(imp.target, f) for f in forbidden):
                        out.append(f"{where} ({why})")
                heavy = imp.target.split(".")[0]
                if heavy in HEAVY:
                    if not any(within(imp.module, allowed) for allowed in HEAVY[heavy]):
                        out.append(f"{where} (only {', '.join(HEAVY[heavy])} may import {heavy})")
                    elif imp.top_level and any(within(imp.module, light) for light in LIGHT):
                        out.append(f"{where} (a light command's module imports {heavy} at start-up)")
    return out


def test_the_tree_keeps_the_package_rules():
    assert violations(REPO) == []


def test_a_wrong_import_is_caught(tmp_path):
    """The checker itself: a detector stage importing the renderer, and the runtime importing the designer."""
    stage = tmp_path / "glintmarkers" / "pipeline"
    stage.mkdir(parents=True)
    (tmp_path / "glintmarkers" / "__init__.py").write_text("")
    (stage / "__init__.py").write_text("")
    (stage / "pupil.py").write_text("from glintmarkers.sim import render_frame\n")
    (stage / "glints.py").write_text("def f():\n    from ..sim.render import render_frame\n")
    (tmp_path / "glintmarkers" / "layout.py").write_text("import glintdesign.codes\n")
    (tmp_path / "glintmarkers" / "cli.py").write_text("import trimesh\n")
    found = violations(tmp_path)
    assert any("pipeline/pupil.py:1" in v and "renderer" in v for v in found)
    assert any("pipeline/glints.py:2" in v and "glintmarkers.sim.render" in v for v in found)
    assert any("layout.py:1" in v and "designer" in v for v in found)
    assert any("cli.py:1" in v and "trimesh" in v for v in found)
