"""gsfmu.control.reference_tables: the shipped gain tables, and how far a design on another machine lies
from them.

A design on another machine is emulated without touching the BLAS configuration: the vehicle
data perturbed at the rounding level (1e-12 relative, every coefficient, seeded), which moves
the LMI problem's data by about what another CPU's arithmetic does and lets the interior-point
solver end elsewhere in its tolerance ball.  Measured (AMD EPYC, OpenBLAS Haswell kernel, two
seeds, docs/design.md "Reference gain tables"): gains 0.18 % / 0.40 % apart (largest entry
difference over a point's largest entry), h_max 0.24 % / 0.22 %, the stepped S-manoeuvre's
segment ends through the FMUs up to 0.85 / 1.0 cm and its peak error 0.9 / 1.1 cm apart.  The
same table run twice with its gains perturbed by 1e-13 (the simulation's own arithmetic)
moves the segment ends by 3e-12 m: the machine dependence is all in the design.
"""
import math

import numpy as np
import pytest

import gsfmu.control.reference_tables as rt
from gsfmu.control.design import DEFAULT_GRID, GRIDS
from gsfmu.control.schedule import GainTable
from gsfmu.control.spec import DesignSpec
from gsfmu.model.params import NPS_AUV, PERTURBABLE, perturbed_params, vehicle_digest

# A fresh design lies this far from the reference (measured above: 0.40 % gains, 0.24 % h_max,
# 1.0 cm at the segment ends, 1.1 cm peak); the bounds leave a factor 2.5-5 for other seeds
# and machines.
FRESH_GAIN_TOL = 0.02            # max relative gain difference
FRESH_H_MAX_TOL = 0.01           # relative
FRESH_END_TOL_M = 0.025          # m, the S-manoeuvre's segment ends and peak error


def _grid(name):
    speeds, yaw_rates, gammas = GRIDS[name]
    return list(speeds), [math.radians(v) for v in yaw_rates], [math.radians(v) for v in gammas]


@pytest.mark.parametrize("name", ["paper", DEFAULT_GRID])
def test_each_reference_is_the_design_of_its_grid_and_passes_its_checks(name):
    """The reference stands for exactly the default inputs of its grid (DesignSpec(), the
    NPS AUV's data, no actuators), records where it was made, and passes the design's
    posterior checks at every point."""
    assert rt.reference_for(*_grid(name), DesignSpec().to_dict()) == rt.reference_path(name)
    table = rt.reference_table(name)
    assert table.meta["vehicle"] == vehicle_digest(NPS_AUV)
    assert table.meta["machine"]["cpu"] and table.meta["versions"]["clarabel"]
    assert {p.get("solver", "clarabel") for p in table.points} == {DesignSpec.from_dict(table.spec).solver}
    assert rt.posterior_checks(table) == []
    assert table.K.shape[:3] == tuple(len(a) for a in GRIDS[name])


def test_the_actuator_reference_is_the_paper_grid_designed_for_the_default_servos():
    """What `gsfmu run scenarios/s_manoeuvre_actuators.toml` takes instead of designing."""
    from pathlib import Path

    from gsfmu.cosim.artifacts import _paper_grid_reference
    from gsfmu.model.actuators import ActuatorParams
    from gsfmu.scenario.scenario import load_scenario
    servos = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre_actuators.toml").actuators
    assert servos == ActuatorParams()
    assert _paper_grid_reference(servos) == rt.reference_path("paper_actuators")
    assert rt.reference_for(*_grid("paper"), DesignSpec().to_dict(), ActuatorParams().to_dict()) == \
        rt.reference_path("paper_actuators")
    table = rt.reference_table("paper_actuators")
    assert table.actuators == servos.to_dict() and table.K.shape[-1] == 22
    assert table.meta["vehicle"] == vehicle_digest(NPS_AUV) and rt.posterior_checks(table) == []
    faster = ActuatorParams(fin_time_constant=0.05)
    assert _paper_grid_reference(faster) is None


def test_the_solver_settings_are_not_design_inputs():
    """Which solver and how tightly say how the LMIs were solved, not which: a design by
    either solver finds the reference (made by Clarabel), a change of the problem does not.
    Every DesignSpec field that chooses the solver or its tolerances is in SOLVER_SETTINGS."""
    import dataclasses
    solver_fields = {f.name for f in dataclasses.fields(DesignSpec) if f.name.startswith(("solver", "cvxopt"))}
    assert set(rt.SOLVER_SETTINGS) == solver_fields
    assert DesignSpec.from_dict(rt.reference_table("paper").spec).solver == "clarabel"
    for spec in (DesignSpec(), DesignSpec(solver="clarabel"), DesignSpec(cvxopt_tol=1e-7, solver_tol=1e-8)):
        assert rt.reference_for(*_grid("paper"), spec.to_dict()) == rt.reference_path("paper")
    assert rt.reference_for(*_grid("paper"), DesignSpec(decay_min=0.3).to_dict()) is None


def test_other_inputs_have_no_reference():
    speeds, yaw_rates, gammas = _grid("paper")
    spec = DesignSpec().to_dict()
    assert rt.reference_for(speeds, yaw_rates, [0.0, math.radians(10.0)], spec) is None
    assert rt.reference_for(speeds, yaw_rates, gammas, {**spec, "zeta_min": 0.6}) is None
    assert rt.reference_for(speeds, yaw_rates, gammas, spec, actuators={"fin_time_constant": 0.1}) is None
    other = perturbed_params({"mass": 1.01})
    assert rt.reference_for(speeds, yaw_rates, gammas, spec, vehicle=other) is None


def test_comparison_measures_the_largest_gain_difference():
    table = rt.reference_table("paper")
    K = table.K.copy()
    K[0, 1, 1, 2, 3] += 0.01 * np.max(np.abs(table.K[0, 1, 1]))
    moved = GainTable(table.speeds, table.yaw_rates, table.gammas, K, table.points, table.spec, table.meta,
                      table.actuators)
    cmp = rt.compare_tables(moved, table)
    assert cmp["max_rel_gain_difference"] == pytest.approx(0.01, rel=1e-9)
    assert cmp["max_rel_h_max_difference"] == 0.0
    assert cmp["checks"] == {"fresh": [], "reference": []}


def test_ensure_artifacts_runs_the_reference_when_no_table_was_designed(tmp_path):
    """``gain_table = "auto"`` with no table in the FMU folder takes the shipped default
    reference (nothing is designed); without ``use_reference`` the designer is called."""
    from pathlib import Path

    from gsfmu.cosim.artifacts import default_reference, ensure_artifacts
    from gsfmu.scenario.scenario import load_scenario
    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre.toml")
    built, messages = [], []
    art = ensure_artifacts(scenario, tmp_path, build=lambda d, table: built.append(table),
                           log=lambda m, level=0: messages.append(m))
    assert default_reference() == rt.reference_path(DEFAULT_GRID)
    assert (tmp_path / "gain_table.json").read_bytes() == rt.reference_path(DEFAULT_GRID).read_bytes()
    assert np.array_equal(art.table.K, rt.reference_table(DEFAULT_GRID).K)
    assert built == [tmp_path / "gain_table.json"]
    assert any("reference gain table" in m for m in messages), messages
    designed = []
    ensure_artifacts(scenario, tmp_path / "custom", design=lambda out: designed.append(out) or
                     rt.reference_table(DEFAULT_GRID).save(out), build=lambda d, table: None,
                     use_reference=False)
    assert designed == [tmp_path / "custom" / "gain_table.json"]


def test_the_library_builds_the_fmus_from_the_table_file(tmp_path, monkeypatch):
    """ensure_artifacts' own builder hands build_all the table's file (what it takes)."""
    import gsfmu.fmu.build.build
    from gsfmu.cosim.artifacts import _build
    calls = []
    monkeypatch.setattr(gsfmu.fmu.build.build, "build_all", lambda out, table, **kw: calls.append((out, table)) or [])
    _build(tmp_path, rt.reference_path("paper"))
    assert calls == [(tmp_path, rt.reference_path("paper"))]


@pytest.fixture(scope="module")
def perturbed_paper_table(tmp_path_factory):
    """The paper grid designed afresh with the vehicle data perturbed at 1e-12 (a design as
    another machine would make it, see the module docstring): its file."""
    from gsfmu.control.design import design_table
    from gsfmu.model.vehicle import Vehicle
    rng = np.random.default_rng(2)
    vehicle = Vehicle(perturbed_params({n: 1.0 + 1e-12 * rng.standard_normal() for n in PERTURBABLE}))
    # By the reference's own solver (Clarabel): the spread of one method between machines.
    spec = DesignSpec.from_dict(rt.reference_table("paper").spec)
    assert spec.solver == "clarabel"
    table = design_table(*_grid("paper"), spec, vehicle=vehicle, workers=2)
    return table.save(tmp_path_factory.mktemp("perturbed") / "paper_perturbed.json")


def test_a_design_on_another_machine_lies_within_the_stated_tolerance(perturbed_paper_table, paper_table):
    cmp = rt.compare_tables(GainTable.load(perturbed_paper_table), paper_table)
    assert cmp["max_rel_gain_difference"] <= FRESH_GAIN_TOL, cmp
    assert cmp["max_rel_h_max_difference"] <= FRESH_H_MAX_TOL, cmp
    assert cmp["checks"] == {"fresh": [], "reference": []}


def test_the_pinned_s_manoeuvre_moves_within_the_stated_tolerance_with_such_a_design(
        perturbed_paper_table, built_fmus):
    """The stepped S-manoeuvre through the FMUs with the perturbed design: every segment end
    and the peak error within FRESH_END_TOL_M of the values tests/cosim/test_cosim.py pins for the
    reference, and the scenario's targets still met."""
    from pathlib import Path

    from support.pins import PINNED_STEP_JOINT, segment_ends_and_peak

    from gsfmu.cosim.run import run
    from gsfmu.scenario.scenario import load_scenario
    sc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre.toml")
    res = run(sc, built_fmus, overrides={"controller": {"gain_table": str(perturbed_paper_table)}})
    assert res.completed
    ends, peak = segment_ends_and_peak(res)
    pinned = PINNED_STEP_JOINT["scenario"]
    assert np.all(np.abs(np.array(ends) - pinned["ends"]) <= FRESH_END_TOL_M), (ends, pinned)
    assert abs(peak - pinned["peak"]) <= FRESH_END_TOL_M
    assert all(e <= sc.end_error_target(k) for k, e in enumerate(ends)), ends
