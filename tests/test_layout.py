"""The layout of the code (DESIGN section 2, README "Layout"), read from the import statements.

* codegen never imports runtime, runtime never imports codegen, common imports neither;
* inside codegen the subpackages import only those before them: model <- control <- library,
  and gaits (model, control); their __init__.py files import nothing;
* no import circle among the modules of codegen, common and runtime (imports inside functions
  count: they are what hid the old tree <-> dynamics circle);
* the build hash of a model covers exactly its generator sources: codegen/library/emit.py and what
  it imports at module level (GENERATOR_SOURCES), the leash library likewise (LEASH_SOURCES).
"""
from __future__ import annotations

import ast
from pathlib import Path

from codegen.library import emit

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("codegen", "common", "runtime")
ALLOWED = {  # codegen subpackage -> the codegen subpackages it may import
    "model": {"model"},
    "control": {"model", "control"},
    "library": {"model", "control", "library"},
    "gaits": {"model", "control", "gaits"},
}


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every module of PACKAGES (packages: their __init__.py)."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((REPO / pkg).rglob("*.py")):
            parts = list(f.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


MODULES = module_files()


def imports(name: str, top_level_only: bool = False) -> set[str]:
    """Modules of PACKAGES that module `name` imports (`from pkg import mod` counts as pkg.mod)."""
    f = MODULES[name]
    package = name if f.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(f.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in MODULES:  # `import a.b.c` of something outside: nothing
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def codegen_part(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if parts[0] == "codegen" and len(parts) > 2 else None


def test_sides_do_not_import_each_other():
    for name in MODULES:
        side = name.split(".")[0]
        for dep in imports(name):
            other = dep.split(".")[0]
            assert not (side == "codegen" and other == "runtime"), f"{name} imports {dep}: codegen never imports runtime"
            assert not (side == "runtime" and other == "codegen"), f"{name} imports {dep}: runtime never imports codegen"
            assert not (side == "common" and other != "common"), f"{name} imports {dep}: common imports neither side"


def test_codegen_subpackages_are_layered():
    for name in MODULES:
        part = codegen_part(name)
        if part is None:
            continue
        if MODULES[name].name == "__init__.py":
            assert not imports(name), f"{MODULES[name]} should only describe its package"
        for dep in imports(name):
            dep_part = codegen_part(dep)
            if dep.startswith("codegen"):
                assert dep_part in ALLOWED[part], f"{name} imports {dep}: codegen/{part} may import {sorted(ALLOWED[part])}"


def test_no_import_circles():
    graph = {name: imports(name) for name in MODULES}
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        path.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                circle = path[path.index(m):] + [m]
                raise AssertionError("import circle: " + " -> ".join(circle))
            if m not in state:
                visit(m)
        path.pop()
        state[n] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)


def closure(name: str) -> set[str]:
    seen, todo = set(), [name]
    while todo:
        n = todo.pop()
        if n not in seen:
            seen.add(n)
            todo.extend(imports(n, top_level_only=True))
    return {n for n in seen if MODULES[n].name != "__init__.py"}


def sources(names: set[str]) -> set[str]:
    return {MODULES[n].relative_to(REPO / "codegen").as_posix() for n in names}


def test_build_hash_covers_exactly_the_generator_sources():
    assert len(set(emit.GENERATOR_SOURCES)) == len(emit.GENERATOR_SOURCES)
    assert set(emit.GENERATOR_SOURCES) == sources(closure("codegen.library.emit"))
    assert set(emit.LEASH_SOURCES) == sources(closure("codegen.control.leash") | {"codegen.library.emit"})
    assert all((emit.CODEGEN_DIR / s).is_file() for s in emit.GENERATOR_SOURCES + emit.LEASH_SOURCES)
