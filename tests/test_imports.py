"""decoup's modules import one way: no module reaches itself through its imports, function-local ones included
(a circle hidden in a function still ties the two modules together), and the configuration imports nothing of the
simulation."""

import ast
import subprocess
import sys

from tests.conftest import REPO


def import_graph() -> dict[str, set[str]]:
    """Every decoup module -> the decoup modules it imports anywhere in its source."""
    files = {".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__"): p
             for p in (REPO / "decoup").rglob("*.py")}
    graph = {}
    for name, path in files.items():
        out = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                out |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
        graph[name] = {m for m in out if m in files and m != name and m != "decoup"}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One path back to its start for every module that has one."""
    found = []
    for start in sorted(graph):
        stack, seen = [(start, [start])], set()
        while stack:
            node, path = stack.pop()
            for nxt in sorted(graph[node]):
                if nxt == start:
                    found.append(path + [start])
                    stack = []
                    break
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, path + [nxt]))
    return found


def test_no_module_imports_itself_through_others():
    graph = import_graph()
    assert len(graph) > 40 and "decoup.sim.robots" in graph["decoup.sim.robot_agent"]  # the graph is read
    assert circles(graph) == []


def test_the_circle_finder_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"], ["b", "c", "a", "b"],
                                                                        ["c", "a", "b", "c"]]


def test_the_configuration_imports_nothing_of_the_simulation():
    code = "import sys, decoup.config; print(' '.join(m for m in sys.modules if m.startswith('decoup')))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    modules = loaded.stdout.split()
    assert "decoup.config" in modules
    assert not [m for m in modules if m.startswith(("decoup.sim", "decoup.control", "decoup.stages"))], modules
