"""The package's layout: no import circle between its modules (every import counted, also
those inside functions), and the layers import one way only: ``transport`` below the
environments, ``rl`` and ``tools`` above them."""

from __future__ import annotations

import ast
import pathlib

PKG = pathlib.Path(__file__).resolve().parents[1] / "excavator_gym"


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (``from . import x`` counts as importing
    the submodule ``x``; an import of a name counts as importing the module that holds it)."""
    modules = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in modules and t != name}
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    out, state = [], {}

    def visit(n, stack):
        state[n] = 1
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                out.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    return out


def test_no_import_circle():
    g = import_graph()
    assert len(g) > 20 and "excavator_gym.transport.client" in g["excavator_gym.env"]
    assert cycles(g) == []


def test_the_cycle_finder_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c", "a"]]


def test_layers_import_one_way():
    g = import_graph()

    def layer(m):
        for prefix, k in (("excavator_gym.transport", 0), ("excavator_gym.rl", 2), ("excavator_gym.tools", 2)):
            if m == prefix or m.startswith(prefix + "."):
                return k
        return 0 if m == "excavator_gym.errors" else 1

    bad = [(m, d) for m, ds in g.items() if m != "excavator_gym" for d in ds if layer(d) > layer(m)]
    assert bad == []
    # The transport knows nothing of the environments.
    assert all(d.startswith("excavator_gym.transport") or d == "excavator_gym.errors" for m, ds in g.items() if layer(m) == 0 for d in ds)


def test_no_module_over_800_lines():
    long = {_module_name(p): n for p in PKG.rglob("*.py") if (n := len(p.read_text().splitlines())) > 800}
    assert long == {}


if __name__ == "__main__":
    for m, ds in sorted(import_graph().items()):
        print(f"{m} -> {', '.join(sorted(ds)) or '(nothing)'}")
