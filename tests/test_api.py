"""The public modules' ``__all__``: declared, every name in it there, every public function and
class of the module in it (a new one is exported or made private, not left in between), and
the examples and docs import only what it exports."""

from __future__ import annotations

import ast
import importlib
import inspect
import re

import pytest

from tests.conftest import ROOT

PACKAGES = ("swarm.rundata", "swarm.sim", "swarm.control", "swarm.estimation", "swarm.model",
            "swarm.agent")
MODULES = ("swarm.config", "swarm.wire.messages", "swarm.net.keys", "swarm.record.reader",
           "swarm.analysis.analyze", "swarm.wire.status")


def public_modules() -> list[str]:
    found = list(MODULES)
    for package in PACKAGES:
        folder = ROOT.joinpath(*package.split("."))
        found += [f"{package}.{p.stem}" for p in sorted(folder.glob("*.py"))
                  if p.stem != "__init__"]
    return found


@pytest.mark.parametrize("name", public_modules())
def test_a_public_module_exports_exactly_its_public_functions_and_classes(name):
    module = importlib.import_module(name)
    exported = getattr(module, "__all__", None)
    assert exported is not None, f"{name}: no __all__"
    assert len(set(exported)) == len(exported), f"{name}: __all__ repeats a name"
    missing = [n for n in exported if not hasattr(module, n)]
    assert not missing, f"{name}: __all__ names what it does not have: {missing}"
    own = [n for n, obj in vars(module).items()
           if not n.startswith("_") and (inspect.isfunction(obj) or inspect.isclass(obj))
           and obj.__module__ == name]
    left_out = sorted(set(own) - set(exported))
    assert not left_out, f"{name}: public but not in __all__ (export it or make it private): " \
                         f"{left_out}"


def imports_of(text: str) -> list[tuple[str, str]]:
    """``(module, name)`` of every ``from swarm... import name`` in Python source."""
    return [(node.module, a.name) for node in ast.walk(ast.parse(text))
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("swarm")
            for a in node.names]


def doc_imports() -> list[tuple[str, str]]:
    """The ``from swarm... import`` lines of the docs' code, read as Python one by one."""
    found = []
    for page in sorted(ROOT.glob("docs/*.md")):
        for line in re.findall(r"^\s*(from swarm[\w.]* import [\w, ]+)$", page.read_text(), re.M):
            found += imports_of(line)
    return found


def test_the_examples_and_docs_import_only_what_modules_export():
    used = [pair for p in sorted(ROOT.glob("examples/*.py")) for pair in imports_of(p.read_text())]
    used += doc_imports()
    assert len(used) >= 6  # the examples' imports were found
    for module_name, name in used:
        module = importlib.import_module(module_name)
        if inspect.ismodule(getattr(module, name, None)):
            continue  # a submodule: from swarm.sim import sweep
        assert name in getattr(module, "__all__", ()), f"{module_name}.{name}: not exported"
