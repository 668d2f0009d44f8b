"""The house's shape, checked: ``limen/``'s subpackages form floors, each importing only
the floors below it (imports inside functions counted); no import cycle; no long
function; and the evolution loop's private methods stay private (the drivers go through
``ask``/``tell``)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMEN = ROOT / "limen"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, modules: set[str]) -> set[str]:
    """The ``limen`` modules ``path`` imports, at module level or inside a function: a
    ``from pkg import name`` imports the module ``pkg.name`` where that is one (submodules),
    else ``pkg`` itself."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = {f"{node.module}.{a.name}" for a in node.names} & modules
            found.update(subs or {node.module})  # names from a package's __init__, else
    return found & modules


def import_graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in LIMEN.rglob("*.py")}
    return {m: imports(p, set(files)) - {m} for m, p in files.items()}


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(m, path):
        state[m] = 1
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state and (found := visit(n, path + [n])):
                return found
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m, [m])):
            return found
    return None


def test_the_walk_finds_a_cycle_where_there_is_one():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
    graph = import_graph()
    assert "limen.training.evaluate" in graph["limen.jobs.evaluate"]  # lazy imports count


def test_no_import_cycle_inside_limen():
    assert cycle(import_graph()) is None


# ---- Floors: a subpackage imports only the floors below its own (limen/__init__.py)

FLOORS = [  # lowest first; packages on one floor do not import each other either
    {"core"},  # plain types: Task, observe mode, sensors, Settings, records, run directory
    {"authoring", "rosio"},  # task builders; ROS messages and bags without ROS
    {"safety"},  # untrusted code: the gate, the tracing process, graphs
    {"training"},  # the inner loop: PPO, one candidate's evaluation, policies
    {"jobs"},  # what a worker runs: evaluate, roll out, transfer
    {"mutators"},  # proposals: offline genes, LLM clients, prompts
    {"genomes"},  # offline genomes trained as data
    {"evolution"},  # the outer loop: ask/tell and its drivers
    {"robot", "report", "task_tools"},  # φ on a robot; what people read; check-task
    {"studies"},  # runs of runs: ablations
    {"cli"},  # the shell
]


def package(module: str) -> str:
    return (module.split(".") + [""])[1]  # "" for ``limen`` itself: its version, a map


def floor_of(module: str) -> int:
    """-1 for ``limen/__init__.py``, which anything may import (``limen.__file__``)."""
    pkg = package(module)
    return -1 if not pkg else next(i for i, f in enumerate(FLOORS) if pkg in f)


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Each import of a module on the same floor or one above, as "a -> b" (a package's
    own modules import each other freely)."""
    return [f"{m} -> {n}" for m in sorted(graph) for n in sorted(graph[m])
            if package(m) != package(n) and floor_of(n) >= floor_of(m)]


def test_every_subpackage_has_a_floor_and_limen_has_no_loose_modules():
    packages = {p.name for p in LIMEN.iterdir() if (p / "__init__.py").is_file()}
    placed = set().union(*FLOORS)
    assert packages == placed, f"unplaced: {packages - placed}, gone: {placed - packages}"
    loose = [p.name for p in LIMEN.glob("*.py") if p.name != "__init__.py"]
    assert not loose, f"modules outside any floor: {loose}"


def test_the_floor_check_finds_an_import_from_below_back_up():
    graph = {"limen.training.checkpoint": {"limen.core.store", "limen.evolution.evolve"},
             "limen.core.store": set(), "limen.evolution.evolve": {"limen.training.checkpoint"},
             "limen.robot.phi": {"limen.report.page"}, "limen.report.page": set()}
    assert upward_imports(graph) == ["limen.robot.phi -> limen.report.page",
                                     "limen.training.checkpoint -> limen.evolution.evolve"]
    # and the real graph sees imports inside functions (jobs.evaluate loads the trainer so)
    assert "limen.training.evaluate" in import_graph()["limen.jobs.evaluate"]


def test_no_subpackage_imports_one_on_its_floor_or_above():
    assert upward_imports(import_graph()) == []


def test_the_ros_nodes_and_tasks_import_limen_as_users_do():
    """Task files reach only the floors a task writer needs (plain types, builders)."""
    for path in (ROOT / "tasks").glob("*.py"):
        used = imports(path, set(import_graph()))
        high = sorted(m for m in used if floor_of(m) > 1)
        assert not high, f"{path.name} imports {high}"


# ---- No long function: a change to one step lands in a function that fits a screen

LONGEST = 80  # lines, decorators and docstring included
LONG_ALLOWED = {  # "module:function" -> why it stays long
    "limen.training.mlp_trainer:make_mlp_trainer":
        "PureJaxRL's make_train: the closures share the trainer's constants (batch shapes, "
        "the network, normalisation) and are traced together; split, each would take ten "
        "arguments and the graph would read no better",
}


def long_functions() -> list[str]:
    found = []
    for path in sorted(LIMEN.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                name = f"{module_name(path)}:{node.name}"
                if length > LONGEST and name not in LONG_ALLOWED:
                    found.append(f"{name} ({length} lines)")
    return found


def test_no_function_in_limen_is_over_80_lines():
    assert long_functions() == []


# ---- Evolution's private parts stay in evolve.py

EVOLVE_PY = "limen/evolution/evolve.py"
EVO_NAMES = {"evo", "evolution"}  # what the code base calls an Evolution, by convention
COLCON_OUTPUT = {"build", "install", "log"}  # copies of ros_ws/src a colcon build leaves


def _private(attr: str) -> bool:
    return attr.startswith("_") and not (attr.startswith("__") and attr.endswith("__"))


def _callee(call: ast.Call) -> str | None:
    f = call.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


class Scope:
    """A module's top level or one function: the names that hold an Evolution in it."""

    def __init__(self, label: str, node, cls: ast.ClassDef | None):
        self.label, self.node, self.cls = label, node, cls
        self.names = set(EVO_NAMES)
        if cls is not None and cls.name == "Evolution":
            self.names.add("self")

    def params(self) -> list[str]:
        if isinstance(self.node, ast.Module):
            return []
        return [a.arg for a in self.node.args.posonlyargs + self.node.args.args]

    def called_as(self) -> list[str]:
        """The names a call to it goes by: the function's, and its class's for __init__."""
        if isinstance(self.node, ast.Module):
            return []
        if self.cls is not None and self.node.name == "__init__":
            return [self.node.name, self.cls.name]
        return [self.node.name]


def scopes(label: str, node, cls=None):
    if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef)):
        yield Scope(label, node, cls)
        cls = None  # a class inside a function is looked at on its own
    for child in ast.iter_child_nodes(node):
        yield from scopes(label, child, node if isinstance(node, ast.ClassDef) else cls)


class EvolutionUses:
    """Where the modules in ``sources`` (label -> source) reach into an Evolution object.

    An expression holds an Evolution when it is ``Evolution(...)``, a name the code base
    uses for one (``evo``, ``evolution``), a name or ``x.attr`` assigned one, a parameter
    that some call passes one to (``run_parallel(self)`` from inside the class, ``Cls(e)``
    reaching ``__init__``), or ``self`` inside ``class Evolution``. Calls are matched to
    functions by name across the modules, followed to a fixed point."""

    def __init__(self, sources: dict[str, str]):
        self.scopes = [s for label, text in sources.items()
                       for s in scopes(label, ast.parse(text))]
        self.attrs = set(EVO_NAMES)  # x.<attr> holds one
        self.receiving: set[tuple[str, object]] = set()  # (callee, position or keyword)
        while self._spread():
            pass

    def holds(self, node, names: set[str]) -> bool:
        if isinstance(node, ast.Name):
            return node.id in names
        if isinstance(node, ast.Attribute):
            return node.attr in self.attrs
        return isinstance(node, ast.Call) and _callee(node) == "Evolution"

    def _receives(self, scope: Scope) -> set[str]:
        offset = 0 if scope.cls is None else 1  # a method's self is not in the call
        return {name for i, name in enumerate(scope.params()) for callee in scope.called_as()
                if (callee, i - offset) in self.receiving or (callee, name) in self.receiving}

    def _spread(self) -> bool:
        """Follow Evolutions one step further (into names, attributes and parameters);
        whether anything new was found."""
        size = (len(self.attrs), len(self.receiving), sum(len(s.names) for s in self.scopes))
        for scope in self.scopes:
            scope.names |= self._receives(scope)
            for node in ast.walk(scope.node):
                if isinstance(node, ast.Assign) and self.holds(node.value, scope.names):
                    scope.names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
                    self.attrs |= {t.attr for t in node.targets if isinstance(t, ast.Attribute)}
                elif isinstance(node, ast.Call) and (callee := _callee(node)):
                    self.receiving |= {(callee, i) for i, a in enumerate(node.args)
                                       if self.holds(a, scope.names)}
                    self.receiving |= {(callee, k.arg) for k in node.keywords
                                       if k.arg and self.holds(k.value, scope.names)}
        return size != (len(self.attrs), len(self.receiving),
                        sum(len(s.names) for s in self.scopes))

    def private_uses(self, exempt: str = EVOLVE_PY) -> list[str]:
        """``label:line: expr._name`` for each private attribute reached through an
        Evolution, outside ``exempt``."""
        return sorted({f"{s.label}:{node.lineno}: {ast.unparse(node)}"
                       for s in self.scopes if s.label != exempt
                       for node in ast.walk(s.node)
                       if isinstance(node, ast.Attribute) and _private(node.attr)
                       and self.holds(node.value, s.names)})


def driver_sources(root: Path = ROOT) -> dict[str, str]:
    """Every module under limen/, ros_ws/ and bench/, by its path from ``root``."""
    files = [p for top in ("limen", "ros_ws", "bench") for p in (root / top).rglob("*.py")
             if not COLCON_OUTPUT & set(p.relative_to(root / top).parts[:1])]
    return {str(p.relative_to(root)): p.read_text() for p in sorted(files)}


def test_the_walk_finds_a_private_use_through_any_name():
    """The shapes today's drivers had (before ask/tell) are all caught; a driver's own
    privates and a NamedTuple's ``_replace`` are not."""
    sources = {
        EVOLVE_PY: "class Evolution:\n    def run(self):\n        return run_parallel(self)\n"
                   "    def _finish(self, r):\n        self._x = r\n",
        "parallel.py": "def run_parallel(k):\n    k._finish({})\n",
        "ablate.py": "def retrain(evo):\n    trainer = Evolution(evo.s, evo.store)\n"
                     "    trainer._train(1)\n    return evo.s.budget._replace(seeds=1)\n",
        "distributed.py": "class Driver:\n    def __init__(self, e, d):\n        self.engine = e\n"
                          "        self._d = d\n    def pump(self):\n"
                          "        self._d.tick()\n        return self.engine._longer()\n"
                          "def drive(x):\n    return Driver(Evolution(x), None)\n",
        "cli.py": "def prompt(s):\n    e = Evolution(s)\n    return e._context(1)\n",
    }
    assert EvolutionUses(sources).private_uses() == [
        "ablate.py:3: trainer._train", "cli.py:3: e._context",
        "distributed.py:7: self.engine._longer", "parallel.py:2: k._finish"]


def test_only_evolve_py_reaches_into_an_evolution():
    """The drivers (sequential, parallel, ROS), ablate, the CLI, the nodes and the bench
    scripts go through Evolution's public ask/tell surface."""
    sources = driver_sources()
    assert EVOLVE_PY in sources and "ros_ws/src/limen_ros/limen_ros/evolve_node.py" in sources
    assert EvolutionUses(sources).private_uses() == []
