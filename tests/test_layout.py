"""The import graph of the code: written-down layers, no arrow up, no cycle, no private name imported.

The layers (docs/layout.md) run from the CLI down to errors and geometry; a module may import from its
own package and from lower layers only. The graph is read from the source (every `import` and
`from ... import`, at module level or inside a function), so a lazy import counts as much as a top one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("eagle_cli", "eval", "data_schemas")

# top to bottom; one entry per layer, packages of a layer may not import each other
LAYERS: list[tuple[str, ...]] = [
    ("eagle_cli.cli",),
    ("eagle_cli.report",),
    ("eagle_cli.train", "eagle_cli.vq3d"),
    ("eagle_cli.vq2d",),
    ("eagle_cli.baselines",),
    ("eagle_cli.model",),
    ("eagle_cli.preprocess", "eval", "eagle_cli.datasets"),
    ("eagle_cli.scale",),
    ("data_schemas", "eagle_cli.synth"),
    ("eagle_cli.config", "eagle_cli.utils", "eagle_cli.inputs"),
    ("eagle_cli.errors", "eagle_cli.geometry", "eagle_cli"),
]


def module_name(path: Path, root: Path) -> str:
    """tests/../eagle_cli/vq2d/run.py -> 'eagle_cli.vq2d.run' (a package's __init__ -> the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def first_party_modules(root: Path) -> dict[str, Path]:
    return {
        module_name(p, root): p
        for pkg in PACKAGES
        for p in sorted((root / pkg).rglob("*.py"))
    }


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, list[str], int]]:
    """Every first-party import in `path`: (imported module, names taken from it, line)."""
    out = []
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join([*base, *([mod] if mod else [])])
            names = [a.name for a in node.names]
            # `from pkg import mod` imports the submodule
            subs = [f"{mod}.{n}" for n in names if f"{mod}.{n}" in modules]
            out += [(s, [], node.lineno) for s in subs]
            rest = [n for n in names if f"{mod}.{n}" not in modules]
            if rest or not subs:
                out.append((mod, rest, node.lineno))
    resolved = []
    for mod, names, line in out:
        while mod and mod not in modules:
            mod = mod.rpartition(".")[0]
        if mod and mod.split(".")[0] in PACKAGES:
            resolved.append((mod, names, line))
    return resolved


def layer_of(module: str) -> tuple[int, str]:
    """(layer index, the layer's package) of a module: the longest package prefix that names a layer."""
    best = (-1, "")
    for i, layer in enumerate(LAYERS):
        for pkg in layer:
            if (module == pkg or module.startswith(pkg + ".")) and len(pkg) > len(best[1]):
                best = (i, pkg)
    return best


def layering_problems(root: Path) -> list[str]:
    """One line per import that goes up a layer or sideways between packages of one layer, per private
    name imported from another module, and per module-level cycle."""
    modules = first_party_modules(root)
    problems: list[str] = []
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        li, lpkg = layer_of(name)
        for target, names, line in imports_of(name, path, modules):
            if target == name:
                continue
            graph[name].add(target)
            ti, tpkg = layer_of(target)
            where = f"{path.relative_to(root)}:{line}"
            if tpkg != lpkg and tpkg != "eagle_cli" and ti <= li:
                problems.append(f"{where}: {name} ({lpkg}) imports {target} ({tpkg}), not a lower layer")
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private:
                problems.append(f"{where}: {name} imports private {', '.join(private)} from {target}")
    problems += [f"import cycle: {' -> '.join(c)}" for c in cycles(graph)]
    return problems


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan), as a closed path."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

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
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append([*sorted(comp), sorted(comp)[0]])

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_tree_has_no_arrow_up_no_cycle_and_no_private_import() -> None:
    problems = layering_problems(REPO)
    assert not problems, "\n".join(problems)


def test_every_package_has_a_layer() -> None:
    modules = first_party_modules(REPO)
    assert [m for m in modules if layer_of(m)[0] < 0] == []


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


@pytest.mark.parametrize(
    ("files", "expected"),
    [
        # model imports vq2d: an arrow up
        ({"eagle_cli/model/a.py": "from eagle_cli.vq2d.b import f\n", "eagle_cli/vq2d/b.py": "f = 1\n"},
         "not a lower layer"),
        # a lazy import inside a function counts too
        ({"eagle_cli/preprocess/a.py": "def g():\n    import eagle_cli.model.b\n",
          "eagle_cli/model/b.py": ""},
         "not a lower layer"),
        # two packages of one layer
        ({"eagle_cli/train/a.py": "from eagle_cli.vq3d import b\n", "eagle_cli/vq3d/b.py": ""},
         "not a lower layer"),
        # a cycle inside one package
        ({"eagle_cli/vq2d/a.py": "from eagle_cli.vq2d.b import y\nx = 1\n",
          "eagle_cli/vq2d/b.py": "from eagle_cli.vq2d.a import x\ny = 1\n"},
         "import cycle: eagle_cli.vq2d.a -> eagle_cli.vq2d.b -> eagle_cli.vq2d.a"),
        # a private name from another module
        ({"eagle_cli/vq2d/a.py": "from eagle_cli.vq2d.b import _hidden\n",
          "eagle_cli/vq2d/b.py": "_hidden = 1\n"},
         "imports private _hidden"),
    ],
)
def test_the_check_finds_each_kind_of_problem(tmp_path: Path, files: dict[str, str], expected: str) -> None:
    _write(tmp_path, {"eagle_cli/__init__.py": "", **files})
    problems = layering_problems(tmp_path)
    assert any(expected in p for p in problems), problems


def test_a_clean_tree_passes(tmp_path: Path) -> None:
    _write(tmp_path, {
        "eagle_cli/__init__.py": "",
        "eagle_cli/vq2d/a.py": "from eagle_cli.model.b import f\nfrom eagle_cli.vq2d import c\n",
        "eagle_cli/vq2d/c.py": "",
        "eagle_cli/model/b.py": "from eagle_cli.errors import E\nf = 1\n",
        "eagle_cli/errors.py": "E = 1\n",
    })
    assert layering_problems(tmp_path) == []
