"""The package's layers, as a test over its import graph (docs/architecture in the README).

Data flow one way: a module imports only from its own layer or below.  Every import counts,
the ones placed inside functions too (they hide a dependency, they do not remove it).  The
few upward imports that remain are listed in ``ALLOWED_UPWARD`` with their reason; a new one,
or any import cycle, fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fiberlab"

#: From the bottom up; a module belongs to the layer of its first name below ``fiberlab``.
LAYERS = (
    ("base", {"errors", "units", "text", "progress", "validate", "estimate", "fitcheck",
              "replicates", "parallel", ""}),  # "": the package's lazy __init__
    ("io", {"io", "config"}),
    ("models", {"modes", "theory", "kappa", "phi_num", "sim", "heavy_cantilever", "pld"}),
    ("stages", {"centerline", "spectra", "shapes", "intrinsic", "oscillation", "stretching",
                "compression", "relaxation", "masses"}),
    ("synth", {"synth"}),  # synthetic data with exact truth: built on the models and stages
    ("results", {"results"}),
    ("report", {"report"}),
    ("drivers", {"pipeline", "outputs", "design", "closed_loop", "cli", "_apidoc"}),
)  # fmt: skip

#: (importer, imported) → why this upward import stays
ALLOWED_UPWARD = {
    ("fiberlab.results", "fiberlab.report.figures"):
        "a result's plot() draws with the one home of figures (late import; figures take "
        "results as arguments, results never need figures to be built)",
    ("fiberlab.spectra", "fiberlab.report.figures"):
        "AlphaFit.plot(), as a result's plot() (late import)",
    ("fiberlab.report.design", "fiberlab.design"):
        "the design page draws the designed population's pressure curve, which the design "
        "model computes (late import)",
}  # fmt: skip


def _modules():
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name, path, modules):
    """Every fiberlab module ``name`` imports, anywhere in its file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" for a in node.names] + [mod]
        else:
            continue
        for t in targets:
            while t and t not in modules and "." in t:
                t = t.rsplit(".", 1)[0]
            if t in modules and t != name and t.startswith("fiberlab"):
                found.add(t)
                break
    return found


@pytest.fixture(scope="module")
def graph():
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _layer(name):
    first = name.split(".")[1] if "." in name else ""
    for i, (_, members) in enumerate(LAYERS):
        if first in members:
            return i
    raise AssertionError(f"{name} is in no layer: add it to LAYERS")


def test_every_module_has_a_layer(graph):
    for name in graph:
        _layer(name)


def test_no_import_reaches_a_higher_layer_unless_listed(graph):
    upward = {(a, b) for a, deps in graph.items() for b in deps if _layer(b) > _layer(a)}
    unlisted = sorted(upward - set(ALLOWED_UPWARD))
    assert not unlisted, "upward imports: " + "; ".join(
        f"{a} ({LAYERS[_layer(a)][0]}) → {b} ({LAYERS[_layer(b)][0]})" for a, b in unlisted)
    stale = sorted(set(ALLOWED_UPWARD) - upward)
    assert not stale, f"listed but gone (remove from ALLOWED_UPWARD): {stale}"
    assert len(ALLOWED_UPWARD) <= 4


def test_the_import_graph_has_no_cycle(graph):
    # Tarjan's strongly connected components, iterative
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(root):
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"
