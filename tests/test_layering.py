"""The import layering (docs/architecture.md): ``core`` <- ``wires`` <- ``emulators`` /
``mcu`` / ``ground`` <- ``bench``, siblings apart, and no import cycles at all.

The tree is read with :mod:`ast`, never imported: every import counts, at module level or
inside a function, absolute or relative, except those under ``if __name__ == "__main__":``
(a program's entry point may reach up) and ``if TYPE_CHECKING:`` (never run).
"""

from __future__ import annotations

import ast
import textwrap
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Package -> layer; a package may import its own layer's package and lower layers only.
LAYERS: dict[str, int] = {"core": 0, "wires": 1, "emulators": 2, "mcu": 2, "ground": 2,
                          "bench": 3}

#: Cycles known and not broken yet, each as the set of its modules. Any other cycle fails,
#: and so does an entry here that no longer matches a cycle (then delete the entry).
@dataclass(frozen=True, slots=True)
class Import:
    """One import statement's effect: ``module`` (at ``path:line``) imports ``target``."""

    module: str
    path: str
    line: int
    target: str


# --- Reading the tree -------------------------------------------------------------------

def find_modules(root: Path, packages: Sequence[str]) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file under the packages
    (a package is its ``__init__``)."""
    out: dict[str, Path] = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _skipped(test: ast.expr) -> bool:
    """``__name__ == "__main__"`` or ``TYPE_CHECKING`` / ``typing.TYPE_CHECKING``."""
    if isinstance(test, ast.Name) and test.id == "TYPE_CHECKING":
        return True
    if isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING":
        return True
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name)
            and test.left.id == "__name__" and len(test.ops) == 1
            and isinstance(test.ops[0], ast.Eq)
            and isinstance(test.comparators[0], ast.Constant)
            and test.comparators[0].value == "__main__")


def _statements(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement of ``tree`` that runs, at any depth (skipped ``if`` bodies
    left out; their ``else`` branches do run)."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If) and _skipped(node.test):
            stack.extend(node.orelse)
        else:
            stack.extend(ast.iter_child_nodes(node))


def _base(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module a ``from`` statement names (its dots resolved)."""
    if not node.level:
        return node.module or ""
    package = module.split(".") if is_package else module.split(".")[:-1]
    package = package[:len(package) - node.level + 1]
    return ".".join([*package, *([node.module] if node.module else [])])


def _resolve(name: str, modules: Mapping[str, Path]) -> str | None:
    """The project module ``name`` means: itself, or its longest known prefix (an
    attribute of a module); None outside the project."""
    parts = name.split(".")
    while parts:
        if (candidate := ".".join(parts)) in modules:
            return candidate
        parts.pop()
    return None


def imports_of(module: str, modules: Mapping[str, Path], root: Path) -> list[Import]:
    """What ``module`` imports: ``from pkg import mod`` is ``pkg.mod`` when that is a
    module, the package (its ``__init__``) otherwise."""
    path = modules[module]
    shown = path.relative_to(root).as_posix()
    is_package = path.name == "__init__.py"
    out: list[Import] = []
    for node in _statements(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            base = _base(module, is_package, node)
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                     for alias in node.names]
        for name in names:
            target = _resolve(name, modules)
            if target is not None and target != module:
                out.append(Import(module, shown, node.lineno, target))
    return sorted(out, key=lambda imp: imp.line)  # stable: a statement's names in order


def import_graph(root: Path, packages: Sequence[str]) -> list[Import]:
    """Every import between the project modules of ``packages`` under ``root``."""
    modules = find_modules(root, packages)
    return [imp for module in modules for imp in imports_of(module, modules, root)]


# --- The two rules ----------------------------------------------------------------------

def layer_violations(imports: Sequence[Import], layers: Mapping[str, int]) -> list[str]:
    """``file:line: imports X (layer Y above Z)`` (or ``beside Z``, for a sibling) for each
    import that goes up, or across to another package of the same layer."""
    out = []
    for imp in imports:
        mine, theirs = imp.module.split(".")[0], imp.target.split(".")[0]
        if mine == theirs or mine not in layers or theirs not in layers:
            continue
        if layers[theirs] > layers[mine]:
            out.append(f"{imp.path}:{imp.line}: imports {imp.target} "
                       f"(layer {theirs} above {mine})")
        elif layers[theirs] == layers[mine]:
            out.append(f"{imp.path}:{imp.line}: imports {imp.target} "
                       f"(layer {theirs} beside {mine})")
    return out


def _components(graph: Mapping[str, Sequence[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(graph[start]))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            nxt = next(edges, None)
            if nxt is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    out.append(sorted(component))
            elif nxt not in index:
                index[nxt] = low[nxt] = len(index)
                stack.append(nxt)
                on_stack.add(nxt)
                work.append((nxt, iter(graph[nxt])))
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
    return out


def _loop(first: str, members: set[str], graph: Mapping[str, Sequence[str]]) -> list[str]:
    """A shortest path ``first -> ... -> first`` inside one component."""
    came: dict[str, str] = {}
    frontier = [first]
    while frontier:
        following = []
        for node in frontier:
            for nxt in graph[node]:
                if nxt == first:
                    path = [node]
                    while path[-1] != first:
                        path.append(came[path[-1]])
                    return [*reversed(path), first]
                if nxt in members and nxt not in came:
                    came[nxt] = node
                    following.append(nxt)
        frontier = following
    raise AssertionError(f"{first} is in no loop")  # a component of 2+ always has one


@dataclass(frozen=True, slots=True)
class Cycle:
    """Modules that import one another in a circle, and one line that shows it."""

    modules: frozenset[str]
    text: str

    def __str__(self) -> str:
        return self.text


def import_cycles(imports: Sequence[Import]) -> list[Cycle]:
    """One per group of modules that import one another in a circle (a strongly connected
    component), shown as its shortest loop from its first module,
    ``a -> b -> a (a.py:3, b.py:10)``, each arrow with the line that makes it."""
    graph: dict[str, list[str]] = {}
    where: dict[tuple[str, str], str] = {}
    for imp in imports:
        graph.setdefault(imp.module, [])
        graph.setdefault(imp.target, [])
        if imp.target not in graph[imp.module]:
            graph[imp.module].append(imp.target)
        where.setdefault((imp.module, imp.target), f"{imp.path}:{imp.line}")
    out = []
    for component in _components(graph):
        if len(component) > 1:
            loop = _loop(component[0], set(component), graph)
            lines = ", ".join(where[a, b] for a, b in zip(loop, loop[1:]))
            also = set(component) - set(loop)
            rest = f"; also in the knot: {', '.join(sorted(also))}" if also else ""
            out.append(Cycle(frozenset(component), f"{' -> '.join(loop)} ({lines}){rest}"))
    return out


# --- The project ------------------------------------------------------------------------

def test_imports_go_down_the_layers_only() -> None:
    problems = layer_violations(import_graph(ROOT, list(LAYERS)), LAYERS)
    assert not problems, "imports against the layering:\n" + "\n".join(problems)


def test_no_import_cycles() -> None:
    cycles = import_cycles(import_graph(ROOT, list(LAYERS)))
    assert not cycles, "import cycles:\n" + "\n".join(map(str, cycles))


def test_the_tree_is_read_at_all() -> None:
    """The checks above pass vacuously if the walk finds nothing: it finds known edges."""
    edges = {(imp.module, imp.target) for imp in import_graph(ROOT, list(LAYERS))}
    assert ("emulators.world", "core.checks") in edges
    assert ("wires.registry", "wires.arcos") in edges
    assert ("bench.panel", "emulators.world") in edges


# --- The checker, on planted trees -------------------------------------------------------

def _plant(root: Path, files: Mapping[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    for package in LAYERS:
        (root / package).mkdir(exist_ok=True)
        (root / package / "__init__.py").touch()


def test_the_checker_catches_upward_and_sibling_imports(tmp_path: Path) -> None:
    _plant(tmp_path, {
        "core/clock.py": """\
            from typing import TYPE_CHECKING
            import wires.base
            if TYPE_CHECKING:
                from bench import panel  # never run: allowed
            def later():
                from bench.panel import Panel  # inside a function: counts
            """,
        "wires/base.py": "import core.clock\n",
        "mcu/prog.py": """\
            from emulators import world
            from core import clock
            if __name__ == "__main__":
                from bench.panel import main  # the entry point: allowed
                main()
            """,
        "emulators/world.py": "from . import sensors\nimport numpy\n",
        "emulators/sensors.py": "from .world import thing\n",  # a cycle, but no layer issue
        "bench/panel.py": "from emulators.world import World\nfrom core import clock\n",
    })
    problems = layer_violations(import_graph(tmp_path, list(LAYERS)), LAYERS)
    assert problems == [
        "core/clock.py:2: imports wires.base (layer wires above core)",
        "core/clock.py:6: imports bench.panel (layer bench above core)",
        "mcu/prog.py:1: imports emulators.world (layer emulators beside mcu)",
    ]


def test_the_checker_catches_a_cycle(tmp_path: Path) -> None:
    _plant(tmp_path, {
        "wires/arcos.py": """\
            from wires.base import Decoder
            def annotate(frame):
                from wires import arcos_server  # lazy, but still a cycle
            """,
        "wires/arcos_server.py": "from .arcos import Packet\n",
        "wires/base.py": "from typing import TYPE_CHECKING\n"
                         "if TYPE_CHECKING:\n    from wires.arcos import Packet\n",
        "ground/a.py": "from . import b\n",
        "ground/b.py": "from ground import c\n",
        "ground/c.py": "import ground.a as again\n",
        "core/free.py": "import core\n",  # the package __init__: no cycle
    })
    cycles = [str(c) for c in import_cycles(import_graph(tmp_path, list(LAYERS)))]
    assert cycles == [
        "ground.a -> ground.b -> ground.c -> ground.a "
        "(ground/a.py:1, ground/b.py:1, ground/c.py:1)",
        "wires.arcos -> wires.arcos_server -> wires.arcos "
        "(wires/arcos.py:3, wires/arcos_server.py:1)",
    ]


def test_from_a_package_import_a_module_or_a_name(tmp_path: Path) -> None:
    """``from pkg import mod`` names ``pkg.mod``; ``from pkg import name`` the package;
    an attribute of a module is that module; outside imports are left out."""
    _plant(tmp_path, {
        "emulators/pioneer/robot.py": "from emulators import world, KINDS\n"
                                      "import emulators.world as w, os, yaml\n"
                                      "from .. import physics\nfrom ..world import World\n"
                                      "from . import motion\nfrom .motion import step\n"
                                      "from .. import REGISTRY\n",
        "emulators/pioneer/__init__.py": "from .robot import Robot\n",
        "emulators/pioneer/motion.py": "",
        "emulators/world.py": "",
        "emulators/physics.py": "",
    })
    modules = find_modules(tmp_path, list(LAYERS))
    robot = imports_of("emulators.pioneer.robot", modules, tmp_path)
    got = [(i.line, i.target) for i in robot]
    assert got == [(1, "emulators.world"), (1, "emulators"), (2, "emulators.world"),
                   (3, "emulators.physics"), (4, "emulators.world"),
                   (5, "emulators.pioneer.motion"), (6, "emulators.pioneer.motion"),
                   (7, "emulators")]
    got = [(i.line, i.target) for i in imports_of("emulators.pioneer", modules, tmp_path)]
    assert got == [(1, "emulators.pioneer.robot")]
