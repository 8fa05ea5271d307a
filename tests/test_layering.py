"""Import layering, from the AST of every module (no regex, nothing imported):

- ``planners/`` imports no simulator, plotting or config library, and nothing of ``hmpc_env``;
- the module import graph of ``hmpc_env`` (and ``planners``) has no cycle.

Every import statement counts, at module level or inside a function (a lazy import is still a
dependency), except those under ``if TYPE_CHECKING:``, which never run.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planners", "hmpc_env", "scenarios")
# import edges allowed despite a cycle (none: the CLI's shared helpers live in hmpc_env.scenario_args and
# hmpc_env.report, so hmpc_env.stress no longer imports hmpc_env.cli)
ALLOWED_EDGES: set[tuple[str, str]] = set()
FORBIDDEN_IN_PLANNERS = ("gymnasium", "highway_env", "hmpc_env", "pygame", "matplotlib", "pydantic", "yaml")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(package: str) -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / package).rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imported_names(path: Path, name: str) -> set[str]:
    """Fully qualified names imported by the module (``from a import b`` gives ``a`` and ``a.b``)."""
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"
    out: set[str] = set()

    def visit(node):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base if is_package else base[:-1]
                base = base[:len(base) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            out.add(prefix)
            out.update(f"{prefix}.{alias.name}" for alias in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def import_graph(packages=PACKAGES) -> dict[str, set[str]]:
    """module -> the project modules it imports (a name that is a module's attribute counts as
    that module)."""
    known = {m: p for pkg in packages for m, p in modules(pkg).items()}
    graph = {}
    for m, p in known.items():
        edges = set()
        for target in imported_names(p, m):
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != m and (m, target) not in ALLOWED_EDGES:
                edges.add(target)
        graph[m] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(u):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state:
                found = dfs(v)
                if found:
                    return found
        state[u] = 2
        stack.pop()
        return None

    for u in sorted(graph):
        if u not in state:
            found = dfs(u)
            if found:
                return found
    return None


@pytest.mark.parametrize("module", sorted(modules("planners")))
def test_planners_import_no_simulator(module):
    path = modules("planners")[module]
    bad = sorted(n for n in imported_names(path, module) if n.split(".")[0] in FORBIDDEN_IN_PLANNERS)
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_the_module_import_graph_is_acyclic():
    graph = import_graph()
    assert len(graph) > 40 and graph["hmpc_env.envs.base"]  # the walk sees the project
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_the_guard_sees_imports_in_functions_and_relative_ones(tmp_path):
    src = tmp_path / "pkg"
    src.mkdir()
    (src / "mod.py").write_text("import os\n"
                                "from typing import TYPE_CHECKING\n"
                                "if TYPE_CHECKING:\n    import gymnasium\n"
                                "def f():\n    from highway_env.road import lane\n"
                                "from . import sibling\n")
    names = imported_names(src / "mod.py", "pkg.mod")
    assert {"os", "highway_env.road", "highway_env.road.lane", "pkg", "pkg.sibling"} <= names
    assert "gymnasium" not in names
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_each_env_id_has_its_env_s_config_class_and_reading_a_scenario_imports_no_simulator() -> None:
    """hmpc eval starts its solver builds after reading the scenario and before importing
    highway-env (hmpc_env.policy.start_solver_builds): reading must not import the simulator."""
    import subprocess
    import sys

    from hmpc_env.envs import CONFIGS, ENVS, config_class, env_class

    assert set(CONFIGS) == set(ENVS)
    for env_id in ENVS:
        assert env_class(env_id).Config is config_class(env_id), env_id
    code = ("import sys; from hmpc_env.config import load_scenario\n"
            "for name in ('left-turn', 'overtake', 'map-left-turn'): load_scenario(name, overrides={})\n"
            "print(sorted(m for m in ('highway_env', 'matplotlib', 'pygame', 'pandas') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
