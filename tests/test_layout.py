"""The layout rules of ARCHITECTURE.md, in both languages.

* Python: the import graph of vdtex has no cycle, counting imports inside functions too (not those
  for type checkers only), and library modules never import the command line, the viewer or the
  demo (but the package re-exports the viewer).
* Rust: the core's files have no cycle of references (a folder's ``mod.rs`` and its own files
  count as one module), and its groups use only the groups of earlier layers, as the table in
  ARCHITECTURE.md orders them.
* Tests: a test file of one module sits where the module does (``tests/io/test_colmap.py`` for
  ``vdtex.io.colmap``).
* Each checker finds a cycle planted in a scratch tree."""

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


def modules(package: Path = PACKAGE) -> dict[str, Path]:
    def name_of(path: Path) -> str:
        parts = [package.name, *path.relative_to(package).with_suffix("").parts]
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    return {name_of(p): p for p in sorted(package.rglob("*.py"))}


def imports(name: str, path: Path, known: set[str], root: str = "vdtex") -> set[str]:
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
    return {m for m in found if m in known and m != name and m != root}


def graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    mods = modules(package)
    known = set(mods)
    return {name: imports(name, path, known, package.name) for name, path in mods.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The cycles a depth-first walk of ``g`` meets (each once, as a path back to its start)."""
    state: dict[str, int] = {}  # 1 on the path, 2 done
    found: list[list[str]] = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in sorted(g.get(m, ())):
            if state.get(n) == 1:
                found.append([*path[path.index(n) :], n])
            elif n not in state:
                visit(n, [*path, n])
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    return found


def test_the_import_graph_has_no_cycle() -> None:
    found = cycles(graph())
    assert not found, "\n".join(" → ".join(c) for c in found)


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


# ----- the Rust core ---------------------------------------------------------------------------

CORE = ROOT / "rust" / "core" / "src"


def rust_modules(src: Path) -> dict[str, Path]:
    """Module path (``pyramid::fill``; ``""`` for lib.rs) → file."""
    out = {}
    for p in sorted(src.rglob("*.rs")):
        parts = list(p.relative_to(src).with_suffix("").parts)
        if parts[-1] in ("mod", "lib"):
            parts = parts[:-1]
        out["::".join(parts)] = p
    return out


def rust_paths(text: str) -> list[str]:
    """Every path the code names: `use` trees expanded (`a::{b, c::d}` → a::b, a::c::d) and
    `crate::`/`super::`/`self::` paths in expressions; comments, strings and the `#[cfg(test)]`
    module at a file's end left out (tests may reach anywhere)."""
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r'"(\\.|[^"\\])*"', '""', text)
    test = re.search(r"#\[cfg\(test\)\]\s*mod \w+", text)
    text = text[: test.start()] if test else text

    def expand(tree: str) -> list[str]:
        tree = re.sub(r"\s+", "", tree)
        i = tree.find("{")
        if i < 0:
            return [tree]
        parts, depth, cur = [], 0, ""
        for ch in tree[i + 1 : -1]:
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
                continue
            depth += (ch == "{") - (ch == "}")
            cur += ch
        return [x for p in [*parts, cur] if p for x in expand(tree[:i] + p)]

    paths = [x for m in re.finditer(r"\buse\s+([^;]+);", text) for x in expand(m.group(1))]
    return paths + re.findall(r"\b((?:crate|super|self)(?:::\w+)+)", text)


def rust_graph(src: Path) -> dict[str, set[str]]:
    """Module → the modules whose items it names (the crate root's re-exports resolve to nothing)."""
    mods = rust_modules(src)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        here = name.split("::") if name else []
        found = set()
        for p in rust_paths(path.read_text(encoding="utf-8")):
            segs = p.split(" as ")[0].split("::")
            if segs[0] == "crate":
                segs = segs[1:]
            elif segs[0] in ("super", "self"):
                base = list(here)
                while segs and segs[0] in ("super", "self"):
                    base = base[:-1] if segs[0] == "super" else base
                    segs = segs[1:]
                segs = base + segs
            elif "::".join([*here, segs[0]]) in mods:
                segs = [*here, *segs]  # a child module named from its parent (`use saved::X`)
            else:
                continue  # another crate
            target = next(("::".join(segs[:k]) for k in range(len(segs), -1, -1) if "::".join(segs[:k]) in mods), "")
            if target not in ("", name):
                found.add(target)
        graph[name] = found
    return graph


def one_module(a: str, b: str) -> bool:
    """A folder's mod.rs and its own files count as one module (it declares and re-exports them,
    they use its types)."""
    parent = lambda m: m.rsplit("::", 1)[0] if "::" in m else ""  # noqa: E731
    return parent(a) == b or parent(b) == a


def file_cycles(src: Path) -> list[list[str]]:
    g = rust_graph(src)
    return cycles({a: {b for b in bs if not one_module(a, b)} for a, bs in g.items()})


def core_layers() -> list[list[str]]:
    """The groups of the core by layer, from ARCHITECTURE.md's table (``| 2 | `geometry`, … |``)."""
    text = (ROOT / "ARCHITECTURE.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| (\d+) \| ((?:`\w+`(?:, )?)+) \|", text, flags=re.M)
    return [re.findall(r"`(\w+)`", groups) for _, groups in sorted(rows, key=lambda r: int(r[0]))]


def layer_violations(src: Path, layers: list[list[str]]) -> list[str]:
    """Groups (top-level modules) that use a group of their own or a later layer."""
    rank = {g: i for i, gs in enumerate(layers) for g in gs}
    bad = []
    for a, bs in rust_graph(src).items():
        ga = a.split("::")[0]
        for b in sorted(bs):
            gb = b.split("::")[0]
            if ga and gb != ga and rank.get(gb, len(layers)) >= rank.get(ga, -1):
                bad.append(f"{a} uses {b}")
    return bad


def test_the_cores_files_have_no_cycle() -> None:
    found = file_cycles(CORE)
    assert not found, "\n".join(" → ".join(c) for c in found)


def test_the_cores_groups_are_the_layers_architecture_md_gives() -> None:
    layers = core_layers()
    groups = {name.split("::")[0] for name in rust_modules(CORE)} - {""}
    assert sorted(g for gs in layers for g in gs) == sorted(groups), "every group in ARCHITECTURE.md, once"
    bad = layer_violations(CORE, layers)
    assert not bad, "\n".join(bad)


def test_the_rust_graph_sees_the_references_it_should() -> None:
    g = rust_graph(CORE)
    assert "pyramid::fill" in g["model::build"] and "model::parts" in g["model::reimage"]
    assert "geometry::surface" in g["view"] and "directions::hemisphere" in g["directions::cull"]
    assert "pyramid::reimage::terms" in g["pyramid::reimage::resplat"]  # a sibling through super::
    assert "model::saved" in g["model"]  # a child named from its parent


# ----- planted cycles: the checkers find them ------------------------------------------------


def write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text, encoding="utf-8")


def test_a_planted_python_cycle_is_found(tmp_path) -> None:
    pkg = tmp_path / "planted"
    write(pkg, {
        "__init__.py": "",
        "a.py": "from .b import f\n",
        "b.py": "def f():\n    from . import c\n",  # inside a function: still a cycle at run time
        "c.py": "import planted.a\n",
        "d.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import f\n",  # not counted
    })  # fmt: skip
    found = cycles(graph(pkg))
    assert found == [["planted.a", "planted.b", "planted.c", "planted.a"]], found


def test_a_planted_rust_cycle_and_a_layer_violation_are_found(tmp_path) -> None:
    src = tmp_path / "src"
    write(src, {
        "lib.rs": "pub mod geo;\npub mod pyr;\npub use geo::mesh::Mesh;\n",
        "geo/mod.rs": "pub mod mesh;\npub mod cells;\npub use mesh::Mesh;\n",
        "geo/mesh.rs": "use super::cells::Key; // a sibling\npub struct Mesh;\n",
        "geo/cells.rs": "pub struct Key;\nfn f() { let _ = crate::geo::mesh::Mesh; }\n",
        "pyr/mod.rs": "pub mod fill;\nuse crate::geo::{cells::Key, mesh::Mesh};\n",
        "pyr/fill.rs": "use super::Thing;\n#[cfg(test)]\nmod tests { use crate::pyr::fill; }\n",
    })  # fmt: skip
    assert [sorted(set(c)) for c in file_cycles(src)] == [["geo::cells", "geo::mesh"]]
    assert layer_violations(src, [["geo"], ["pyr"]]) == []
    assert layer_violations(src, [["pyr"], ["geo"]]) == ["pyr uses geo", "pyr uses geo::cells", "pyr uses geo::mesh"]


# ----- tests mirror the package --------------------------------------------------------------

#: Test files that test behaviour across modules, not one module: why each.
ACROSS = {
    "test_crash_safety.py": "saves killed at random moments (every writer)",
    "test_export.py": "OBJ/GLB/EXR exports opened by other tools",
    "test_fuzz.py": "every reader, through tests/fuzzing.py",
    "test_layout.py": "these rules",
    "test_notebook.py": "the README's notebook",
    "test_persist.py": "the .vdt model file (core files::persist and model::saved)",
    "test_ranges.py": "numbers out of range in every parameter",
    "test_recon.py": "the core's texture reconstruction (texture::recon)",
    "test_stubs.py": "the native module's stubs",
}


def test_a_test_of_one_module_sits_where_the_module_does() -> None:
    """``tests/io/test_colmap.py`` for ``vdtex.io.colmap``, ``tests/cli/test_cli.py`` for the
    package ``vdtex.cli`` as a whole."""
    tests = ROOT / "tests"
    bad = []
    for path in sorted(tests.rglob("test_*.py")):
        rel = path.relative_to(tests)
        if len(rel.parts) == 1 and rel.name in ACROSS:
            continue
        module = PACKAGE.joinpath(*rel.parts[:-1], rel.name.removeprefix("test_"))
        package = module.with_suffix("")
        # A package tested as a whole: its folder's own test (tests/viewer/test_viewer.py).
        whole = len(rel.parts) > 1 and package.name == rel.parts[-2] and (package.parent / "__init__.py").is_file()
        if not (module.is_file() or (package / "__init__.py").is_file() or whole):
            bad.append(f"tests/{rel}: no python/vdtex/{module.relative_to(PACKAGE)}")
    assert not bad, "\n".join(bad)
    names = [p.name for p in tests.rglob("test_*.py")]
    assert len(names) == len(set(names)), "pytest needs distinct test file names"
