"""The package's layers point one way (issue 13): every import inside dobsyn goes to the same
or a lower layer, there is no import cycle, no ``_private`` name is imported across modules,
and reading a configuration loads neither the compiled simulator (numba) nor the solvers."""

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "dobsyn"

LAYERS = [
    {"errors", "engines", "files", "outputs", "examples", "progress", "threads", "units",
     "helper"},
    {"lti", "margins", "expr", "search", "digital.realization", "lsim", "identification.response",
     "identification.structures", "identification.frequency", "identification.data",
     "identification.tables", "identification.recording", "identification.steps",
     "identification.opcua"},
    {"options", "plant", "interpolation", "stable_form", "reduction", "measured", "models",
     "weights", "family", "loop", "scenario", "spec", "config", "designfile",
     "identification.fit", "identification.diagnostics", "identification.uncertainty",
     "identification.identify", "identification.frd", "identification"},
    {"synthesis", "synthesis.hinf", "synthesis.convex", "synthesis.fixed", "synthesis.fsp",
     "prefilter"},
    {"certificates", "digital", "digital.discretization", "digital.sampled", "digital.runtime",
     "digital.sample_time", "simulation", "simulation.kernel", "simulation.assemble",
     "simulation.metrics", "simulation.accuracy", "simulation.runs", "simulation.montecarlo"},
    {"objective", "synthesis.choice", "design_result"},
    {"design"},
    {"baselines", "compare", "optimality", "report", "export", "batch", "cli", "__init__"},
]
LAYER = {m: i for i, layer in enumerate(LAYERS) for m in layer}


def _modules() -> dict[str, Path]:
    out = {}
    for p in SRC.rglob("*.py"):
        rel = p.relative_to(SRC).with_suffix("")
        name = ".".join(rel.parts)
        out[name.removesuffix(".__init__") if name != "__init__" else "__init__"] = p
    return out


def _imports(name: str, path: Path):
    """(target module, imported names) of every relative import in the module."""
    pkg = name.split(".")[:-1] if not path.name == "__init__.py" else name.split(".")
    if name == "__init__":
        pkg = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg[:len(pkg) - (node.level - 1)] if node.level > 1 else pkg
            mod = ".".join(base + ([node.module] if node.module else []))
            names = [a.name for a in node.names]
            if not mod:   # from . import x: x is a module or a package attribute
                for n in names:
                    yield (n if n in LAYER else "__init__"), [n]
            else:
                yield mod, names


def test_every_module_has_a_layer():
    assert set(_modules()) <= set(LAYER), set(_modules()) - set(LAYER)


def test_imports_point_down_and_name_no_private_helper():
    bad = []
    for name, path in _modules().items():
        for target, names in _imports(name, path):
            if target == "__init__" and names == ["__version__"]:
                continue   # package metadata
            if LAYER[target] > LAYER[name]:
                bad.append(f"{name} (layer {LAYER[name]}) imports {target} (layer {LAYER[target]})")
            bad += [f"{name} imports private {target}.{n}" for n in names
                    if n.startswith("_") and n != "__version__"]
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    graph = {name: {t for t, _ in _imports(name, path) if t != "__init__"}
             for name, path in _modules().items()}
    state: dict[str, int] = {}

    def visit(n, stack):
        state[n] = 1
        for m in graph.get(n, ()):
            if state.get(m) == 1:
                raise AssertionError(" -> ".join(stack + [n, m]))
            if m not in state:
                visit(m, stack + [n])
        state[n] = 2
    for n in graph:
        if n not in state:
            visit(n, [])


def test_a_layering_violation_is_detected(tmp_path, monkeypatch):
    """The check itself can fail: a model module importing the simulator is reported."""
    fake = dict(_modules())
    bad = tmp_path / "plant.py"
    bad.write_text("from .simulation import simulate_batch\n")
    fake["plant"] = bad
    monkeypatch.setattr(sys.modules[__name__], "_modules", lambda: fake)
    try:
        test_imports_point_down_and_name_no_private_helper()
    except AssertionError as e:
        assert "plant (layer 2) imports simulation (layer 4)" in str(e)
    else:
        raise AssertionError("the violation was not reported")


def test_reading_a_config_loads_no_numba_and_no_solver():
    code = ("import sys, dobsyn; from dobsyn.examples import example_path; "
            "s = dobsyn.load_config(example_path('process')); s.family().members(); "
            "print(sorted(m for m in ('numba', 'cvxpy', 'clarabel') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]", out
