import math

import numpy as np
import pytest

from gsfmu.model.trim import TABLE_I_POINTS, trim_helix
from gsfmu.model.vehicle import Vehicle


@pytest.fixture(scope="session")
def vehicle():
    return Vehicle()


@pytest.fixture(scope="session")
def table_i_trims(vehicle):
    """The six design trims of the paper, keyed by (V, yaw rate deg/s, gamma deg)."""
    return {pt: trim_helix(pt[0], math.radians(pt[1]), math.radians(pt[2]), vehicle) for pt in TABLE_I_POINTS}


@pytest.fixture(scope="session")
def paper_table():
    """The gain table of the paper's six design points: the shipped reference
    (gsfmu.control.reference_tables), so that every pinned result is the same on every machine;
    tests/control/test_reference_tables.py designs it afresh and checks it against this one."""
    from gsfmu.control.reference_tables import reference_table
    return reference_table("paper")


@pytest.fixture(scope="session")
def paper_points(paper_table, table_i_trims, vehicle):
    """(trim, eq. 59 linearization, K) at each design point, keyed like table_i_trims."""
    from gsfmu.model.linearize import error_linearization
    out = {}
    for key, tr in table_i_trims.items():
        i, j, k = next(r["index"] for r in paper_table.points if np.allclose(r["eta"], tr.eta.as_array()))
        out[key] = (tr, error_linearization(tr, vehicle, coords="eq59"), paper_table.K[i, j, k])
    return out


@pytest.fixture(scope="session")
def actuator_table(tmp_path_factory):
    """The paper grid designed for the default actuators: a copy of the shipped reference
    (gsfmu.control.reference_tables "paper_actuators"), its file."""
    import shutil

    from gsfmu.control.reference_tables import reference_path
    out = tmp_path_factory.mktemp("actuator_table") / "gain_table_actuators.json"
    shutil.copyfile(reference_path("paper_actuators"), out)
    return out


@pytest.fixture(scope="session")
def built_fmus(paper_table, tmp_path_factory):
    """The three FMUs, built once per session with the paper table embedded."""
    from gsfmu.fmu.build.build import build_all
    d = tmp_path_factory.mktemp("fmus")
    table = paper_table.save(d / "gain_table.json")
    return {p.stem: p for p in build_all(d, table)}


@pytest.fixture(scope="session")
def default_table():
    """The gain table ``make main`` runs with: DesignSpec() on the default grid
    (gsfmu.control.design.DEFAULT_GRID), the shipped reference (gsfmu.control.reference_tables)."""
    from gsfmu.control.reference_tables import reference_table
    return reference_table("envelope")


@pytest.fixture(scope="session")
def default_fmus(default_table, tmp_path_factory):
    """The three FMUs with the default table embedded (what ``gsfmu run`` builds), once per session."""
    from gsfmu.fmu.build.build import build_all
    d = tmp_path_factory.mktemp("default_fmus")
    table = default_table.save(d / "gain_table.json")
    return {p.stem: p for p in build_all(d, table)}


# Fixtures that need a compiler (the FMU build, the C hosts) or the LMI design: a test that
# uses one, directly or through another fixture, is marked slow, so that
# `pytest -m "not slow"` is the fast subset (no compiler, no design; README "Quick start").
SLOW_FIXTURES = {"built_fmus", "paper_table", "paper_points", "actuator_table", "c_host", "c_hosts", "lean_plant",
                 "default_table", "default_fmus"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if SLOW_FIXTURES & set(item.fixturenames):
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def short_scenario(tmp_path):
    """Table I's first 45 s (its first two segments: one switch, at 40 s) as a scenario file."""
    from pathlib import Path

    from gsfmu.scenario.scenario import load_scenario
    s_manoeuvre = Path(__file__).resolve().parent.parent / "scenarios" / "s_manoeuvre.toml"
    text = s_manoeuvre.read_text().replace("stop_time_s = 200.0", "stop_time_s = 45.0")
    third_segment = text.rindex("[[segment]]", 0, text.index("# 2: "))
    path = tmp_path / "short.toml"
    targets = "end_error_m = [0.01, 0.10, 0.10, 0.01, 0.10, 0.10, 0.01]"     # one per segment: the first two
    assert targets in text
    path.write_text((text[:third_segment] + text[text.index("[initial]"):]).replace(targets, "end_error_m = [0.01, 0.10]"))
    sc = load_scenario(path)
    assert sc.stop_time == 45.0 and [s.t_start for s in sc.segments] == [0.0, 40.0]
    return path
