"""The package's layout: no import cycles between its modules, and modules readable in one sitting."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "jaxmoto"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """jaxmoto modules imported anywhere in the file, inside functions too: a deferred import
    is still a dependency (only ``if TYPE_CHECKING:`` blocks, for annotations, are skipped)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for n in ast.walk(node)}  # fmt: skip
    out = set()
    for s in ast.walk(tree):
        if id(s) in skip:
            continue
        if isinstance(s, ast.Import):
            out |= {a.name for a in s.names if a.name.startswith("jaxmoto")}
        elif isinstance(s, ast.ImportFrom):
            base = s.module or ""
            if s.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (s.level - 1)]
                base = ".".join(anchor + ([s.module] if s.module else []))
            if base.startswith("jaxmoto"):
                out.add(base)
                out |= {f"{base}.{a.name}" for a in s.names}  # "from . import x" imports a module
    return out


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: {i for i in _imports(p) if i in modules and i != m} for m, p in modules.items()}


def test_no_module_imports_itself_through_a_cycle():
    graph = _graph()
    # A package's __init__ runs before its submodules: importing jaxmoto.x.y imports jaxmoto.x.
    for m in list(graph):
        for dep in list(graph[m]):
            parent = dep.rpartition(".")[0]
            while parent.startswith("jaxmoto") and parent != m and not m.startswith(parent + "."):
                graph[m].add(parent)
                parent = parent.rpartition(".")[0]
    state: dict[str, int] = {}
    cycles = []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append([*stack[stack.index(d) :], d])
            elif d not in state:
                visit(d, [*stack, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_cycle_check_finds_a_cycle_when_there_is_one(tmp_path, monkeypatch):
    pkg = tmp_path / "jaxmoto"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "a.py").write_text("from .b import x\n")
    (pkg / "sub" / "b.py").write_text("from jaxmoto.sub.a import y\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", pkg)
    with pytest.raises(AssertionError, match=r"jaxmoto\.sub\.a -> jaxmoto\.sub\.b -> jaxmoto\.sub\.a"):
        test_no_module_imports_itself_through_a_cycle()


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_modules_are_readable_in_one_sitting(path):
    # The brief's "about 400 lines", with some slack for long docstrings; no module is exempt.
    limit = 460
    n = len(path.read_text().splitlines())
    assert n <= limit, f"{path.relative_to(PACKAGE)} has {n} lines"
