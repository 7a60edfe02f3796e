"""The PNG figures of a run (gsfmu.report.figures): the body-axes position errors and the
figures a results file gives."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import gsfmu.cosim.run as cosim
from gsfmu.report.figures import body_fixed_errors, figures
from gsfmu.results.summary import write_results
from gsfmu.scenario.scenario import load_scenario


def _columns(n, psi):
    t = np.linspace(0.0, 10.0, n)
    zero = np.zeros(n)
    d = {"time": t, "plant.lambda.phi": zero, "plant.lambda.theta": zero, "plant.lambda.psi": np.full(n, psi)}
    for a, e in zip("xyz", (1.0, 0.0, 0.0)):          # the vehicle 1 m north of its reference
        d[f"plant.p.{a}"] = np.full(n, e)
        d[f"reference.ref.p.{a}"] = zero
    return d


@pytest.mark.parametrize("psi", [0.0, math.pi / 2, -2.0])
def test_body_errors_rotate_the_ned_error_into_the_vehicle_axes(psi):
    """Heading psi, error 1 m north: along-track cos(psi), cross-track -sin(psi) (north lies to
    port of an east-going vehicle), vertical 0; the length is kept."""
    e = body_fixed_errors(_columns(5, psi))
    assert e == pytest.approx(np.tile([math.cos(psi), -math.sin(psi), 0.0], (5, 1)), abs=1e-12)
    assert np.linalg.norm(e, axis=1) == pytest.approx(np.ones(5), rel=1e-12)


@pytest.mark.slow
def test_a_run_gets_its_figures(built_fmus, tmp_path):
    sc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre.toml")
    sc = dataclasses.replace(sc, stop_time=20.0)
    write_results(tmp_path, cosim.run(sc, built_fmus, progress=False))
    names = {p.name for p in figures(tmp_path / "results.csv", tmp_path / "figures")}
    assert {"fig13_position_errors.png", "fig13b_position_errors_body.png", "fig19_thrust.png"} <= names
    assert all((tmp_path / "figures" / n).stat().st_size > 10_000 for n in names)
