"""The API reference builds with warnings as errors and documents every public name."""

from __future__ import annotations

import importlib
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx", reason="the docs dependencies are in the test extra")
pytest.importorskip("numpydoc")
pytest.importorskip("myst_parser")
from sphinx.util.inventory import InventoryFile

ROOT = Path(__file__).resolve().parent.parent
MODULES = [
    "mares_ea",
    "mares_ea.mares",
    "mares_ea.vehicle",
    "mares_ea.vehicles",
    "mares_ea.bottom",
    "mares_ea.export",
    "mares_ea.store",
]


def build(docs: Path, out: Path) -> subprocess.CompletedProcess[str]:
    """sphinx-build with -W: a warning (a broken cross-reference, a malformed docstring, a
    page missing from the tree) fails."""
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    command += ["-d", str(out / ".doctrees"), str(docs), str(out)]
    return subprocess.run(command, capture_output=True, text=True)


@pytest.fixture(scope="module")
def documented(tmp_path_factory) -> set[str]:
    """Every Python object name in the built reference's inventory."""
    out = tmp_path_factory.mktemp("html")
    run = build(ROOT / "docs", out)
    assert run.returncode == 0, run.stderr
    with open(out / "objects.inv", "rb") as f:
        inventory = InventoryFile.load(f, "", lambda base, uri: uri)
    return {
        name for kind, entries in inventory.items() if kind.startswith("py:") for name in entries
    }


def public(module_name: str) -> list[tuple[str, object]]:
    module = importlib.import_module(module_name)
    return [
        (f"{module_name}.{name}", getattr(module, name))
        for name in module.__all__
        if not inspect.ismodule(getattr(module, name))
    ]


def public_methods(cls: type) -> list[str]:
    return [
        name
        for name, member in vars(cls).items()
        if not name.startswith("_")
        and (
            inspect.isfunction(member) or isinstance(member, (classmethod, staticmethod, property))
        )
    ]


def resolve(name: str) -> object:
    """The object a dotted name documents (a class member as stored in the class, so that a
    classmethod or property is the same object under every name of its class)."""
    parts = name.split(".")
    for split in range(len(parts), 0, -1):
        module = sys.modules.get(".".join(parts[:split]))
        if module is not None:
            break
    else:
        return None
    obj: object = module
    for part in parts[split:]:
        try:
            obj = inspect.getattr_static(obj, part)
        except AttributeError:
            return None
    return obj


def same_object_documented(name: str, documented: set[str]) -> bool:
    """``name`` is in the reference, or its object is under another public name
    (``mares_ea.mares.Scenario`` is ``mares_ea.Scenario``)."""
    if name in documented:
        return True
    obj = resolve(name)
    tail = name.rpartition(".")[2]
    return any(o.endswith("." + tail) and resolve(o) is obj for o in documented)


# Public members without a docstring when the reference was set up, in modules this change
# did not touch. Each is a gap to close in its module (then delete it here: the test fails
# for an entry that has its docstring, so the list only shrinks).
KNOWN_UNDOCUMENTED = {
    "mares_ea.Fixed.spec",
    "mares_ea.LinearPlant.n_states",
    "mares_ea.LinearPlant.n_inputs",
    "mares_ea.LinearPlant.state_names",
    "mares_ea.LinearPlant.input_names",
    "mares_ea.LinearPlant.output_names",
    "mares_ea.Normal.spec",
    "mares_ea.SampledController.integrator_names",
    "mares_ea.SweepResult.n_samples",
    "mares_ea.TruncatedNormal.spec",
    "mares_ea.Uncertainty.specs",
    "mares_ea.Uniform.spec",
    "mares_ea.mares.MaresParameters.from_array",
    "mares_ea.mares.MaresParameters.as_dict",
    "mares_ea.vehicle.Vehicle.name",
    "mares_ea.vehicle.Vehicle.parameters",
    "mares_ea.vehicle.VehicleParameters.as_dict",
    "mares_ea.bottom.FollowScenario.name",
    "mares_ea.export.SampledController.integrator_names",
}


@pytest.mark.parametrize("module_name", MODULES)
def test_every_public_name_is_in_the_reference(documented, module_name):
    missing = [n for n, _ in public(module_name) if not same_object_documented(n, documented)]
    assert not missing, f"not in the API reference: {missing}"


@pytest.mark.parametrize("module_name", MODULES)
def test_every_public_class_function_and_method_has_a_docstring(module_name):
    # Constants carry their docstrings in the source, where autodoc reads them; the
    # reference check above covers them.
    undocumented = set()
    for name, obj in public(module_name):
        if (inspect.isclass(obj) or inspect.isfunction(obj)) and not inspect.getdoc(obj):
            undocumented.add(name)
        if inspect.isclass(obj):
            undocumented |= {
                f"{name}.{m}" for m in public_methods(obj) if not inspect.getdoc(getattr(obj, m))
            }
    known = {
        k for k in KNOWN_UNDOCUMENTED if k.rpartition(".")[0].rpartition(".")[0] == module_name
    }
    assert undocumented - known == set(), "no docstring"
    assert known - undocumented == set(), "documented now: delete from KNOWN_UNDOCUMENTED"


@pytest.mark.parametrize("module_name", MODULES)
def test_every_public_method_is_in_the_reference(documented, module_name):
    missing = [
        f"{name}.{m}"
        for name, obj in public(module_name)
        if inspect.isclass(obj)
        for m in public_methods(obj)
        if not same_object_documented(f"{name}.{m}", documented)
    ]
    assert not missing, f"not in the API reference: {missing}"


def test_a_broken_cross_reference_fails_the_build(tmp_path):
    # The build must be able to fail: a copy of the docs with one reference to a name that
    # does not exist.
    docs = tmp_path / "docs"
    subprocess.run(["cp", "-r", str(ROOT / "docs"), str(docs)], check=True)
    page = docs / "conventions.md"
    page.write_text(page.read_text() + "\nSee {func}`mares_ea.no_such_function`.\n")
    run = build(docs, tmp_path / "out")
    assert run.returncode != 0
    assert "no_such_function" in run.stderr
