"""The paper's design specification (section 7.1) as a named spec: its weights as printed, on
the physical signals, and the damping cone, read back from a designed table."""
import dataclasses
import math

import pytest

from gsfmu.control.design import design_table
from gsfmu.control.schedule import GainTable
from gsfmu.control.spec import PAPER_SPEC, SPECS, DesignSpec

PAPER_WEIGHTS = {"W1": (0.01,) * 6, "W2": (0.01,) * 4 + (15.0, 20.0), "W3": (2.0, 1.0, 2.0, 5.0, 0.02),
                 "W4": (10.0,) * 5}


def test_physical_weights_invert_from_physical_weights():
    spec = DesignSpec.from_physical_weights(**DesignSpec().physical_weights())
    for name, w in DesignSpec().physical_weights().items():
        assert getattr(spec, name) == pytest.approx(getattr(DesignSpec(), name), rel=1e-12)
        assert spec.physical_weights()[name] == pytest.approx(w, rel=1e-12)


def test_the_named_specs():
    assert SPECS["project"] == DesignSpec() and SPECS["paper"] is PAPER_SPEC
    for name, w in PAPER_WEIGHTS.items():
        assert PAPER_SPEC.physical_weights()[name] == pytest.approx(w, rel=1e-12)
    assert (PAPER_SPEC.zeta_min, PAPER_SPEC.decay_min) == (0.7, 0.0)


@pytest.mark.slow
def test_a_table_designed_with_the_paper_spec_carries_it_and_meets_its_cone(tmp_path):
    out = tmp_path / "paper_design.json"
    design_table([2.0], [0.0], [0.0], spec=PAPER_SPEC, workers=1).save(out)
    table = GainTable.load(out)
    spec = DesignSpec.from_dict(table.spec)
    for name, w in PAPER_WEIGHTS.items():
        assert spec.physical_weights()[name] == pytest.approx(w, rel=1e-12)
    assert spec.zeta_min == 0.7 and spec.decay_min == 0.0
    (rec,) = table.points
    assert rec["min_damping"] >= 0.7 - 1e-6
    # The radius bound is inactive: the fastest pole is far inside it (the paper: 24.7 rad/s).
    assert rec["fastest_pole"] < 0.1 * PAPER_SPEC.radius_max
    assert math.isfinite(rec["hinf_norm"]) and rec["hinf_norm"] <= rec["gamma_bound"] * (1 + 1e-6)


def test_the_shipped_paper_design_is_the_paper_spec_on_the_paper_grid():
    """scenarios/gain_tables/paper_design.json (scenarios/s_manoeuvre_paper_design.toml's
    table): the paper's weights and cone read back, its six points, every point and the
    dense check between them inside the cone."""
    from pathlib import Path

    from gsfmu.control.design import GRIDS
    path = Path(__file__).resolve().parents[2] / "scenarios" / "gain_tables" / "paper_design.json"
    table = GainTable.load(path)
    spec = DesignSpec.from_dict(table.spec)
    assert dataclasses.replace(spec, solver=PAPER_SPEC.solver) == PAPER_SPEC   # designed with Clarabel
    for name, w in PAPER_WEIGHTS.items():
        assert spec.physical_weights()[name] == pytest.approx(w, rel=1e-12)
    speeds, yaw_rates, gammas = GRIDS["paper"]
    assert [math.degrees(v) for v in table.yaw_rates] == pytest.approx(yaw_rates)
    assert [math.degrees(v) for v in table.gammas] == pytest.approx(gammas)
    assert all(p["min_damping"] >= spec.zeta_min - 1e-6 for p in table.points)
    between = table.meta["between_nodes"]
    assert between["outside_region"] == [] and between["worst"]["min_damping"]["value"] >= spec.zeta_min - 1e-6
