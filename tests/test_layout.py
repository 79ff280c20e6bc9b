"""The package's layout: no import cycles between its modules, layers that only point down, and no
module grown into several."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "jaxmoto"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported(path: Path, modules) -> set[tuple[str, str | None]]:
    """(module, name) for every ``import``/``from ... import`` of jaxmoto in the file, at module
    level and inside functions (``if TYPE_CHECKING:`` blocks skipped); name is None where a module
    itself is imported (``from . import viewer`` imports the module jaxmoto.outputs.viewer)."""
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
            out |= {(a.name, None) for a in s.names if a.name.split(".")[0] == "jaxmoto"}
        elif isinstance(s, ast.ImportFrom):
            base = s.module or ""
            if s.level:
                anchor = package.split(".")
                base = ".".join(anchor[: len(anchor) - (s.level - 1)] + ([s.module] if s.module else []))
            if base.split(".")[0] == "jaxmoto":
                out |= {(f"{base}.{a.name}", None) if f"{base}.{a.name}" in modules else (base, a.name)
                        for a in s.names}  # fmt: skip
    return out


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: {t for t, _ in _imported(p, modules) if t in modules and t != m} for m, p in modules.items()}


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


# -- layers that only point down (issue 23.6) --------------------------------------------------
# Each module belongs to one layer; a module may import from its own layer and from the layers
# ALLOWED names for it, nothing else.  The schema (the one owner of dataset names and codes) sits
# below the survey kernel that fills it and the outputs that read it.
LAYERS = {  # module-name prefix -> layer; the longest prefix wins
    "jaxmoto._checks": "checks",
    "jaxmoto.core": "core",
    "jaxmoto.yeh_chen": "yeh_chen",
    "jaxmoto.whipple": "whipple",
    "jaxmoto.survey": "survey",
    # The registry of models (name or import path -> LinearModel): a table of the model packages,
    # below everything that looks a model up by the name a file or spec stores.
    "jaxmoto.survey.registry": "registry",
    # run_survey composes a survey: the kernel, an executor, the HDF5 writer and the sinks.
    "jaxmoto.survey.run": "pipeline",
    "jaxmoto.executors": "executors",
    "jaxmoto.outputs.schema": "schema",
    "jaxmoto.outputs.optimisation_schema": "schema",
    "jaxmoto.outputs": "outputs",
    # A command (python -m jaxmoto.outputs.layout_doc) that builds example survey specs to document.
    "jaxmoto.outputs.layout_doc": "cli",
    "jaxmoto.optimization": "optimize",
    "jaxmoto.cli": "cli",
    "jaxmoto.analyze_cli": "cli",
    "jaxmoto.__main__": "cli",
    "jaxmoto": "api",  # the package's __init__: the public names, re-exported from below
}
_BASE = {"checks"}  # input checks and JAX set-up: a leaf every layer may use
_MODELS = {"yeh_chen", "whipple"}
ALLOWED = {
    "checks": set(),
    "core": _BASE,
    "yeh_chen": _BASE | {"core"},
    "whipple": _BASE | {"core"},
    "registry": _BASE | {"core"} | _MODELS,
    "schema": _BASE | {"core"},
    "survey": _BASE | {"core", "registry", "schema"} | _MODELS,
    "executors": _BASE | {"survey", "registry", "schema", "core"},
    # A model's own figures (the paper's) plot that model: outputs may read the model packages.
    "outputs": _BASE | {"schema", "core", "registry"} | _MODELS,
    "pipeline": _BASE | {"survey", "executors", "outputs", "registry", "schema", "core"} | _MODELS,
    "optimize": _BASE | {"pipeline", "survey", "outputs", "registry", "schema", "core"} | _MODELS,
    "api": _BASE | {"core", "registry", "survey", "executors", "schema", "outputs", "pipeline", "optimize"} | _MODELS,
    "cli": _BASE | {"core", "registry", "survey", "executors", "schema", "outputs", "pipeline", "optimize", "api"}
    | _MODELS,
}
# The version string is a fact of the distribution, not of the API layer: any module may read it.
ANYWHERE = {("jaxmoto", "__version__")}

# Imports that break the rule today, each being fixed under the issue named: the test fails on any
# other violation, and on an entry here that no longer occurs, so the list only shrinks.  An entry
# is (importing module, imported module), or (importing module, "module:_name") for a private name
# taken from another package.
ALLOWED_FOR_NOW = {
    # issue 23.6: Sobol's reader checks the quantity's name with the survey's vocabulary (the names
    # of the per-design quantities belong with the dataset names, in the schema).
    ("jaxmoto.outputs.sobol", "jaxmoto.survey.quantities"),
}


def _layer(module: str) -> str:
    prefix = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    assert prefix != "jaxmoto" or module == "jaxmoto", f"{module} belongs to no layer: add its package to LAYERS"
    return LAYERS[prefix]


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _violations() -> set[tuple[str, str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    found = set()
    for m, path in modules.items():
        for target, name in _imported(path, modules):
            if (target, name) in ANYWHERE:
                continue
            if _layer(target) != _layer(m) and _layer(target) not in ALLOWED[_layer(m)]:
                found.add((m, target))
            elif name is not None and name.startswith("_") and _package(target) != _package(m):
                found.add((m, f"{target}:{name}"))  # a private name is its own package's business
    return found


def test_layers_only_import_downwards():
    found = _violations()
    new = sorted(found - ALLOWED_FOR_NOW)
    assert not new, "imports against the layering (ALLOWED): " + "; ".join(f"{a} -> {b}" for a, b in new)
    gone = sorted(ALLOWED_FOR_NOW - found)
    assert not gone, "fixed, so delete from ALLOWED_FOR_NOW: " + "; ".join(f"{a} -> {b}" for a, b in gone)


def test_the_layering_check_finds_an_upward_and_a_private_import(tmp_path, monkeypatch):
    pkg = tmp_path / "jaxmoto"
    for sub in ("core", "survey", "outputs"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "core" / "a.py").write_text("def f():\n    from ..survey.b import g\n")  # deferred: still an edge
    (pkg / "survey" / "b.py").write_text("from ..core.a import _private, f\n")
    (pkg / "outputs" / "c.py").write_text("from .. import __version__\nfrom ..core import a\n")  # both allowed
    monkeypatch.setattr(__import__(__name__), "PACKAGE", pkg)
    assert _violations() == {("jaxmoto.core.a", "jaxmoto.survey.b"), ("jaxmoto.survey.b", "jaxmoto.core.a:_private")}


# Cohesion, not a line count, decides a module's size (issue 23): a module that does one thing may
# be long.  This guard only catches a module that has plainly grown into several (the largest is
# under 460 lines today).
MAX_MODULE_LINES = 1000


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_has_grown_into_several(path):
    n = len(path.read_text().splitlines())
    assert n <= MAX_MODULE_LINES, f"{path.relative_to(PACKAGE)} has {n} lines: split it where its parts separate"
