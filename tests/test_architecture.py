"""The architecture contract of docs/architecture.md, checked the way CI checks it.

``lint-imports`` (import-linter) runs the layers and forbidden contracts of pyproject.toml;
these tests show that it passes on the package as it is, that it does fail on an upward
import, and they check what import-linter does not: no cycle between modules, imports inside
functions included.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _module_imports(root: Path) -> dict[str, set[str]]:
    """``{module: swarm modules it imports}`` from the source, every import statement counted."""
    modules = {}
    for path in (root / "swarm").rglob("*.py"):
        parts = path.relative_to(root).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, *([node.module] if node.module else [])])
                found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                          for a in node.names}
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph``, or ``None``."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if n == "swarm":  # the root package itself holds only __version__
                continue
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_no_import_cycle_between_modules():
    assert _cycle(_module_imports(ROOT)) is None, " -> ".join(_cycle(_module_imports(ROOT)))


def test_cycle_finder_finds_a_cycle():
    graph = {"swarm.a": {"swarm.b"}, "swarm.b": {"swarm.c"}, "swarm.c": {"swarm.a"}}
    assert _cycle(graph) == ["swarm.a", "swarm.b", "swarm.c", "swarm.a"]
    assert _cycle({"swarm.a": {"swarm.b"}, "swarm.b": set()}) is None


def test_sim_and_node_do_not_import_each_other():
    graph = _module_imports(ROOT)
    for a, b in (("swarm.sim", "swarm.node"), ("swarm.node", "swarm.sim")):
        wrong = {(m, n) for m, ns in graph.items() if m.startswith(a + ".")
                 for n in ns if n.startswith(b + ".")}
        assert not wrong, wrong


def _lint(root: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(root))
    return subprocess.run([str(LINT), str(root / "pyproject.toml"), "--no-cache", "--no-logo"],
                          cwd=root, env=env, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def lint_available():
    if not LINT.exists():
        pytest.fail(f"{LINT} is missing: install the test extras (tools/test does)")


def test_the_contracts_hold(lint_available):
    r = _lint(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "5 kept, 0 broken" in r.stdout, r.stdout


@pytest.mark.parametrize("module, line", [
    # A law that reads the config, the simulator that reaches into a robot process, the wire
    # format that pulls in Zenoh, the analysis or the recorder that needs the simulator, run
    # data that needs it, the network layer that knows a message or the config: each one
    # breaks a contract.
    ("swarm/control/iol.py", "from swarm import config as _cfg  # noqa"),
    ("swarm/sim/engine.py", "import swarm.node.robot  # noqa"),
    ("swarm/wire/messages.py", "import zenoh  # noqa"),
    ("swarm/analysis/recording.py", "import swarm.sim.engine  # noqa"),
    ("swarm/record/simrun.py", "from swarm.sim.engine import simulate  # noqa"),
    ("swarm/rundata/trace.py", "import swarm.sim.streams  # noqa"),
    ("swarm/net/keys.py", "import swarm.wire.messages  # noqa"),
    ("swarm/net/session.py", "from swarm import config as _cfg  # noqa"),
])
def test_an_upward_import_breaks_the_contract(tmp_path, lint_available, module, line):
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "swarm", copy / "swarm",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", copy / "pyproject.toml")
    target = copy / module
    target.write_text(target.read_text() + f"\n{line}\n")
    r = _lint(copy)
    assert r.returncode != 0, r.stdout
    assert "BROKEN" in r.stdout and "0 broken" not in r.stdout, r.stdout
