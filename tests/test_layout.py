"""The package's layout rules (README, Layout).

- The numerical core is three packages with one-way imports: ``model`` imports only itself;
  ``control`` imports ``model`` and itself; ``guidance`` imports ``model``, ``control`` and
  itself; each may also import ``gsfmu.errors`` and ``gsfmu.conventions``.
- No import cycle between modules anywhere in the package (imports inside functions count).
- Only ``gsfmu.cli`` and ``gsfmu.__main__`` import ``gsfmu.cli``: the library never calls the
  command line.
- Every exception class the package defines derives from ``gsfmu.errors.GsfmuError``.
- No function or method is longer than 100 lines.
- The co-simulation layer loads no pythonfmu (and no fmpy before a run).

These check structure, not maths.
"""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "gsfmu"
SHARED = {"gsfmu.errors", "gsfmu.conventions"}
CORE_RULES = {"model": ("model",), "control": ("model", "control"), "guidance": ("model", "control", "guidance")}
MAX_FUNCTION_LINES = 100


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _imports(module: str) -> set[str]:
    """The gsfmu modules ``module`` imports anywhere in its file (relative imports resolved;
    ``from package import name`` counts as the submodule when ``name`` is one)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "gsfmu"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "gsfmu":
                continue
            subs = {f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES}
            out |= subs or {target}
            if len(subs) < len(node.names):
                out.add(target)
    return {m for m in out if m in MODULES} - {module}


GRAPH = {m: _imports(m) for m in MODULES}


@pytest.mark.parametrize("package", sorted(CORE_RULES))
def test_the_numerical_core_imports_one_way(package):
    allowed = {"gsfmu"} | SHARED
    bad = {}
    for module, deps in GRAPH.items():
        if module.split(".")[1:2] != [package]:
            continue
        outside = {d for d in deps if d not in allowed and d.split(".")[1] not in CORE_RULES[package]}
        if outside:
            bad[module] = sorted(outside)
    assert not bad, f"gsfmu.{package} may import only {CORE_RULES[package]}, errors and conventions: {bad}"


def test_the_rule_above_sees_an_outside_import(tmp_path):
    """The rule can fail: a core module importing the master is an outside import."""
    assert "gsfmu.master" not in GRAPH["gsfmu.model.vehicle"]
    assert any(d.startswith("gsfmu.master") for d in GRAPH["gsfmu.cosim.run"])


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    # A package's __init__ that re-exports its submodules is not a cycle with them.
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in GRAPH.items()}
    assert not _cycles(graph), f"import cycles: {_cycles(graph)}"


def test_the_cycle_check_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_only_the_command_line_imports_the_command_line():
    bad = {m: sorted(d for d in deps if d == "gsfmu.cli" or d.startswith("gsfmu.cli."))
           for m, deps in GRAPH.items() if not (m.startswith("gsfmu.cli") or m == "gsfmu.__main__")}
    bad = {m: d for m, d in bad.items() if d}
    assert not bad, f"library modules importing gsfmu.cli: {bad}"


def test_every_exception_derives_from_gsfmu_error():
    import importlib

    from gsfmu.errors import GsfmuError
    loose = []
    for module in MODULES:
        if module.startswith("gsfmu.fmu.build.runtime") or module == "gsfmu.__main__":
            continue
        mod = importlib.import_module(module)
        for name, obj in vars(mod).items():
            if (isinstance(obj, type) and issubclass(obj, BaseException) and obj.__module__ == module
                    and not issubclass(obj, GsfmuError)):
                loose.append(f"{module}.{name}")
    assert not loose, f"exceptions outside GsfmuError: {loose}"


def test_no_function_is_over_100_lines():
    long = {}
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[f"{module}.{node.name}"] = n
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"


def test_the_cosimulation_layer_loads_no_pythonfmu_and_no_fmpy_before_a_run():
    code = ("import sys; import gsfmu.cosim.run, gsfmu.cosim.wiring, gsfmu.results.metrics, gsfmu.results.summary, "
            "gsfmu.results.files, gsfmu.scenario.scenario, gsfmu.master, "
            "gsfmu.campaign, gsfmu.export, gsfmu.fmu.interface; "
            "print(sorted(m for m in ('pythonfmu', 'fmpy') if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert loaded == "[]"


def test_the_check_above_sees_an_import_of_pythonfmu():
    """The subprocess check can fail: gsfmu.fmu.base (an adapter) does load pythonfmu."""
    code = "import sys, gsfmu.fmu.base; print('pythonfmu' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip() == "True"
