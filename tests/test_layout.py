"""The package's layout rules (ARCHITECTURE.md): the import graph of vdtex has no cycle, counting
imports inside functions too (not those for type checkers only), and library modules never import
the command line, the viewer or the demo (but the package re-exports the viewer)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import vdtex

PACKAGE = Path(vdtex.__file__).parent
APPLICATIONS = ("vdtex.cli", "vdtex.demo", "vdtex.viewer", "vdtex.__main__")
#: Applications a library module may import: the package re-exports vdtex.view and Viewer.
REEXPORTS = {"vdtex": {"vdtex.viewer"}}


def is_application(m: str) -> bool:
    return any(m == a or m.startswith(a + ".") for a in APPLICATIONS)


def module_name(path: Path) -> str:
    parts = ["vdtex", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The vdtex modules `name` imports anywhere in its file (the package `vdtex` itself excluded:
    every submodule's parent is imported first, which is no dependency of its own)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only = {
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and ast.unparse(block.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            if node.module is not None:  # `from . import x` uses x, not the package's namespace
                found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return {m for m in found if m in known and m != name and m != "vdtex"}


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {name: imports(name, path, known) for name, path in mods.items()}


def test_the_import_graph_has_no_cycle() -> None:
    g = graph()
    state: dict[str, int] = {}  # 1 on the path, 2 done
    cycles: list[list[str]] = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in sorted(g[m]):
            if state.get(n) == 1:
                cycles.append([*path[path.index(n) :], n])
            elif n not in state:
                visit(n, [*path, n])
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    assert not cycles, "\n".join(" → ".join(c) for c in cycles)


def test_library_modules_never_import_the_command_line_or_the_demo() -> None:
    g = graph()
    bad = {
        m: sorted(d for d in deps if is_application(d) and d not in REEXPORTS.get(m, set()))
        for m, deps in g.items()
        if not is_application(m)
    }
    bad = {m: deps for m, deps in bad.items() if deps}
    assert not bad, bad


def test_the_graph_sees_the_imports_it_should() -> None:
    # The checks above are only as good as the parse: known edges must be found.
    g = graph()
    assert "vdtex.cli.parser" in g["vdtex.cli"] and "vdtex.errors" in g["vdtex.model"]
    assert "vdtex.io" in g["vdtex.cli.render"] and "vdtex.cli.common" in g["vdtex.cli.render"]
    assert "vdtex.errors" in g["vdtex.io.colmap"]


ROOT = Path(__file__).resolve().parents[1]


def test_every_design_reference_names_a_section_of_docs_design() -> None:
    """Comments cite docs/DESIGN.md as `DESIGN.md §N` or `DESIGN.md §N, "Part"`."""
    design = (ROOT / "docs" / "DESIGN.md").read_text(encoding="utf-8")
    sections: dict[str, str] = {}
    for part in re.split(r"^## ", design, flags=re.M)[1:]:
        number = part.split(".", 1)[0]
        sections[number] = part
    cite = re.compile(r'DESIGN\.md §(\d+)(?:, "([^"]+)")?')
    found = 0
    bad = []
    for path in sorted(ROOT.glob("**/*")):
        if path.suffix not in (".rs", ".py", ".md", ".wgsl") or any(p.startswith(".") for p in path.parts):
            continue
        if "target" in path.parts:
            continue
        for i, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            for m in cite.finditer(line):
                found += 1
                body = sections.get(m.group(1))
                if body is None or (m.group(2) and f"**{m.group(2)}" not in body):
                    bad.append(f"{path.relative_to(ROOT)}:{i}: {m.group(0)}")
    assert found > 40, found  # the scan sees the citations
    assert not bad, "\n".join(bad)
