"""The package's layout rules (README, Layout): the numerical core imports nothing of the
co-simulation layer, the co-simulation layer loads no pythonfmu (and no fmpy before a run),
and no source module outgrows 500 lines.  These check structure, not maths."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "gsfmu"
CORE = ("conventions", "kinematics", "params", "vehicle", "trim", "linearize", "synthesis", "schedule",
        "controller", "closed_loop", "reference", "errors", "design", "analysis", "actuators", "synthesis_plant")


def _imported_gsfmu_modules(path: Path) -> set[str]:
    """The gsfmu modules a source file imports (relative imports resolved, first level)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = (node.module or "").split(".")[0]
            out |= {base} if base else {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("gsfmu."):
            out.add(node.module.split(".")[1])
    return out


@pytest.mark.parametrize("module", CORE)
def test_the_numerical_core_imports_only_the_core(module):
    outside = _imported_gsfmu_modules(SRC / f"{module}.py") - set(CORE)
    assert not outside, f"gsfmu.{module} imports {sorted(outside)}, which are not in the numerical core"


def test_the_cosimulation_layer_loads_no_pythonfmu_and_no_fmpy_before_a_run():
    code = ("import sys; import gsfmu.cosim, gsfmu.metrics, gsfmu.scenario, gsfmu.master, gsfmu.campaign, "
            "gsfmu.export, gsfmu.fmu.interface; print(sorted(m for m in ('pythonfmu', 'fmpy') if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert loaded == "[]"


def test_the_check_above_sees_an_import_of_pythonfmu():
    """The subprocess check can fail: gsfmu.fmu.base (an adapter) does load pythonfmu."""
    code = "import sys, gsfmu.fmu.base; print('pythonfmu' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip() == "True"


def test_no_source_module_is_over_500_lines():
    long = {str(p.relative_to(SRC)): n for p in SRC.rglob("*.py") if (n := len(p.read_text().splitlines())) > 500}
    assert not long, f"modules over 500 lines: {long}"
