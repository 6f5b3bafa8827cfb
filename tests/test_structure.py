"""House rules that keep the code readable: short functions in the core, no import circle,
and a test suite laid out by subject.

The code rules are read from the source with ast, so imports inside functions and under
TYPE_CHECKING count like any other.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "lifefish_addon"
MAX_LINES = 80


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that module ``name`` imports, anywhere in its body."""
    package = name if _is_package(path) else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            # A submodule named in ``from pkg import name`` is what is imported; any
            # other name comes from pkg's __init__.
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                       for a in node.names]
        else:
            continue
        found |= {t for t in targets if t in modules and t != name}
    return found


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_in_the_package():
    modules = _modules()
    graph = {name: imports_of(name, path, modules) for name, path in modules.items()}
    assert graph["lifefish_addon.core.simulate"], "the import reader found nothing"
    found = circles(graph)
    assert not found, "modules that import each other: " + "; ".join(
        " <-> ".join(g) for g in found)


def test_the_circle_finder_finds_circles():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_function_level_and_type_checking_imports_count(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .b import g\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\n"
                              "if TYPE_CHECKING:\n    from . import a\n")
    mods = {"pkg": pkg / "__init__.py", "pkg.a": pkg / "a.py", "pkg.b": pkg / "b.py"}
    graph = {n: imports_of(n, p, mods) for n, p in mods.items()}
    assert circles(graph) == [["pkg.a", "pkg.b"]]


def test_no_function_in_the_package_over_80_lines():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_LINES:
                    long.append(f"{path.name}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, f"functions over {MAX_LINES} lines: " + ", ".join(long)


def re_exports(path: Path) -> list[str]:
    """The names a module lists in __all__ without defining them itself."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    own = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    own |= {t.id for n in tree.body if isinstance(n, ast.Assign)
            for t in n.targets if isinstance(t, ast.Name)}
    listed = [name for n in tree.body if isinstance(n, ast.Assign)
              and any(isinstance(t, ast.Name) and t.id == "__all__" for t in n.targets)
              for name in ast.literal_eval(n.value)]
    return sorted(set(listed) - own)


def test_the_blender_layer_re_exports_nothing():
    """A caller imports a name from the module that holds it (issue 21: no re-exports)."""
    for path in sorted((PACKAGE / "blender").glob("*.py")):
        assert re_exports(path) == [], f"{path.name} re-exports {re_exports(path)}"


def test_the_re_export_finder_finds_them(tmp_path):
    mod = tmp_path / "m.py"
    mod.write_text("from x import y\nz = 1\ndef f():\n    pass\n__all__ = ['y', 'z', 'f']\n")
    assert re_exports(mod) == ["y"]


TESTS = Path(__file__).resolve().parent


def test_one_test_file_per_core_module_and_no_two_test_files_share_a_name():
    """tests/core/test_<module>.py for each module of core/ and for nothing else; no two
    test files anywhere under tests/ share a basename (tests/blender's files are imported
    by their basename, so one more of a name would break the bpy runs)."""
    core = {p.stem for p in (PACKAGE / "core").glob("*.py") if p.stem != "__init__"}
    tested = {p.stem.removeprefix("test_") for p in (TESTS / "core").glob("test_*.py")}
    assert core - tested == set(), "core modules without tests/core/test_<module>.py"
    assert tested - core == set(), "files in tests/core that name no core module"
    names = [p.name for p in TESTS.rglob("test_*.py")]
    assert len(names) > 40, "the test finder found too little"
    assert sorted(n for n in set(names) if names.count(n) > 1) == []
