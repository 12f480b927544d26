"""The package's layout (issue 15): imports point down only -- every import between
sub-packages goes to a lower layer, and no import cycle among the package's modules,
counting the imports inside functions too (a cycle hidden in a function is still two
modules that need each other) -- and no module over 650 lines.  Both read the
source files only (no import, no Taichi)."""
import ast
import os

PACKAGE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                       "taichi_sph")
MAX_LINES = 650


def _modules():
    """{dotted module name: file path} of every module of the package."""
    out = {}
    for root, _, files in os.walk(PACKAGE):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(root, f)
                rel = os.path.relpath(path, os.path.dirname(PACKAGE))[:-3]
                name = rel.replace(os.sep, ".")
                out[name[:-len(".__init__")] if name.endswith(".__init__") else name] = path
    return out


def _imports(mods):
    """{module: set of package modules it imports}, `from . import x` resolved to the
    submodule x where there is one."""
    edges = {}
    for name, path in mods.items():
        pkg = name if path.endswith("__init__.py") else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = pkg.split(".")
                    parts = parts[:len(parts) - node.level + 1]
                    target = ".".join(parts + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] == "taichi_sph":
                    for a in node.names:
                        sub = f"{target}.{a.name}"
                        deps.add(sub if sub in mods else target)
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.split(".")[0] == "taichi_sph"}
        edges[name] = deps & set(mods)
    return edges


def _cycles(edges):
    """Every cycle of the import graph, each as a list of modules (Tarjan's strongly
    connected components of more than one module, or a module importing itself)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges.get(v, ()):
                out.append(sorted(comp))
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    edges = _imports(_modules())
    assert "taichi_sph.simulation" in edges["taichi_sph"]  # the graph is read at all
    assert _cycles(edges) == []


def test_the_cycle_check_finds_a_cycle():
    """The check itself: the graph of the package plus one upward import (core.kernel
    importing the command line) has a cycle."""
    edges = _imports(_modules())
    edges["taichi_sph.core.kernel"] = edges["taichi_sph.core.kernel"] | {"taichi_sph.cli"}
    assert any("taichi_sph.core.kernel" in c for c in _cycles(edges))


# the layers, lowest first: a module may import from its own layer and the ones below
LAYERS = [{"core", "version"}, {"data"}, {"scenes", "analysis"}, {"io", "progress", "preflight"},
          {"render"}, {"simulation"}, {"(package)"}, {"lab"}, {"cli"}]


def _layer(module):
    part = module.split(".")[1] if "." in module else "(package)"
    return next(k for k, names in enumerate(LAYERS) if part in names)


def _upward(edges):
    """The imports from a layer to a higher one: [(module, what it imports)]."""
    return sorted((a, b) for a, deps in edges.items() for b in deps if _layer(b) > _layer(a))


def test_imports_point_down():
    """Every import between sub-packages goes to a lower layer (LAYERS: core; data; scenes
    and analysis; io, progress and preflight; render; simulation; the package's front;
    lab, the study and validate commands; cli), never up; one upward import (core.kernel
    importing the command line) is found."""
    edges = _imports(_modules())
    assert {m.split(".")[1] for m in edges if "." in m} <= set().union(*LAYERS)
    assert _upward(edges) == []
    edges["taichi_sph.core.kernel"] = edges["taichi_sph.core.kernel"] | {"taichi_sph.cli"}
    assert _upward(edges) == [("taichi_sph.core.kernel", "taichi_sph.cli")]


def test_no_module_over_650_lines():
    long = {name: n for name, path in _modules().items()
            if (n := sum(1 for _ in open(path, encoding="utf-8"))) > MAX_LINES}
    assert long == {}


def _packages(edges):
    """The import graph between sub-packages (taichi_sph.X.* collapsed to X; the package's
    own modules are their own nodes), without the imports inside one sub-package."""
    def part(m):
        return m.split(".")[1] if "." in m else "(package)"
    out = {}
    for a, deps in edges.items():
        out.setdefault(part(a), set()).update(part(b) for b in deps if part(b) != part(a))
    return out


def test_sub_packages_of_one_layer_do_not_import_each_other_both_ways():
    """Layers allow imports within a layer; between sub-packages that must still be one
    way (scenes and analysis share a layer: one may use the other, not both).  The check
    finds a cycle made by one import from analysis back into scenes and from scenes into
    analysis."""
    edges = _imports(_modules())
    pk = _packages(edges)
    assert _cycles(pk) == [], _cycles(pk)
    pk.setdefault("scenes", set()).add("analysis")
    pk.setdefault("analysis", set()).add("scenes")
    assert ["analysis", "scenes"] in _cycles(pk)
