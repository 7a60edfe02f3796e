"""Running the exported files in third-party masters (libcosim through libcosimpy, ecos through
ecospy) and reading their results: the other side of gsfmu.export, used by the interop tests and
benchmarks/interop.py."""
from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from gsfmu.export.osp import OSP_NS
from gsfmu.export.ssp import SSV_NS
from gsfmu.export.values import FIXED_STEP


def osp_schema_text() -> bytes | None:
    """The OSP system-structure XSD that libcosim validates against, as embedded in the
    ``libcosimc`` library shipped with libcosimpy (None if libcosimpy is not installed or the
    schema is not found in it)."""
    try:
        import libcosimpy
    except ImportError:
        return None
    libdir = Path(libcosimpy.__file__).parent / "libcosimc"
    for lib in sorted(libdir.glob("libcosimc*.so*")) + sorted(libdir.glob("*.dll")):
        data = lib.read_bytes()
        k = data.find(f'targetNamespace="{OSP_NS}"'.encode())
        if k < 0:
            continue
        start = data.rfind(b"<xs:schema", 0, k)
        end = data.find(b"</xs:schema>", k)
        if start >= 0 and end >= 0:
            return data[start:end + len(b"</xs:schema>")]
    return None


@dataclass
class ThirdPartyRun:
    """A run of an exported file by a third-party master (libcosim, ecos): ``t`` (s) and
    ``values[(slave, var)]`` at every communication point (t[0] = start), ``steps`` macro
    steps, ``wall`` seconds (loading, instantiation and simulation; libcosim: not the
    reading of the results, ecos: with it, see :func:`run_ecos`)."""
    t: "object"
    values: dict
    steps: int
    wall: float

    def columns(self, keys):
        """The values of ``keys`` [(slave, var)] side by side: one row per communication point."""
        import numpy as np
        return np.column_stack([self.values[k] for k in keys])


def run_libcosim(config, stop: float, variables, ssp: bool = False, max_steps: int = 400_000) -> ThirdPartyRun:
    """Run ``config`` (an ``OspSystemStructure.xml``, or with ``ssp`` an ``.ssp``/``.ssd``/SSP
    folder) with libcosimpy until ``stop`` and record ``variables`` [(slave, Real variable)].

    ECCO's last step may overshoot ``stop``; libcosim's time-series observer leaves out the
    last step, so its values are taken from a last-value observer."""
    import time

    import numpy as np
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.WARNING)
    wall0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(str(config)) if ssp else CosimExecution.from_osp_config_file(str(config))
    idx = {i.name.decode(): i.index for i in ex.slave_infos()}
    vr = {s: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for s, i in idx.items()}
    series = CosimObserver.create_time_series(buffer_size=max_steps)
    last = CosimObserver.create_last_value()
    ex.add_observer(series)
    ex.add_observer(last)
    for s, v in variables:
        series.start_time_series(idx[s], vr[s][v], CosimVariableType.REAL)
    if not ex.simulate_until(int(round(stop * 1e9))):
        from libcosimpy._internal import get_last_error_message
        raise RuntimeError(f"libcosim stopped at t = {ex.status().current_time * 1e-9:g} s: "
                           f"{get_last_error_message()}")
    wall = time.perf_counter() - wall0
    t_end = ex.status().current_time * 1e-9
    values, t = {}, None
    for s, v in variables:
        tt, _, vals = series.time_series_real_samples(idx[s], vr[s][v], from_step=0, sample_count=max_steps)
        if len(tt) >= max_steps:
            raise RuntimeError(f"more than {max_steps} steps: raise max_steps")
        final = last.last_real_values(idx[s], [vr[s][v]])[0]
        values[(s, v)] = np.append(np.array(vals, dtype=float), final)
        t = np.append(np.array(tt, dtype=float) * 1e-9, t_end)
    return ThirdPartyRun(t, values, len(t) - 1, wall)


def ssp_parameter_set_names(ssp) -> list[str]:
    """The distinct names of the ``ssv:ParameterSet``s in an SSP's ``SystemStructure.ssd``
    (``ssp``: an ``.ssp`` archive, an SSP folder or the ``.ssd`` itself), in document order."""
    ssp = Path(ssp)
    if ssp.is_dir():
        ssp = ssp / "SystemStructure.ssd"
    if zipfile.is_zipfile(ssp):
        with zipfile.ZipFile(ssp) as z:
            text = z.read("SystemStructure.ssd")
    else:
        text = ssp.read_bytes()
    names = [e.get("name") for e in ET.fromstring(text).iter(f"{{{SSV_NS}}}ParameterSet")]
    return list(dict.fromkeys(names))


def run_ecos(ssp, stop: float, variables, parameter_set: str | None = None, step: float = FIXED_STEP,
             start: float = 0.0) -> ThirdPartyRun:
    """Run an SSP (``.ssp``, SSP folder or ``.ssd``) in ecos (ecospy) with fixed steps of
    ``step`` from ``start`` to ``stop``, the SSD's parameter set ``parameter_set`` applied
    (default: its only one; the exported SSD has one, named after the scenario), and record
    ``variables`` [(slave, Real variable)] at every communication point.

    ecos's fixed-step algorithm is Jacobi and its clock adds ``step`` to a float at every
    step, so ``t`` drifts off the communication points (59.99999999999663 s after 6000 steps
    of 10 ms); the run takes round((stop - start) / step) single steps and records after
    each.  ``wall`` includes that reading (six Reals per step cost about a tenth of a 200 s
    S-manoeuvre)."""
    import time

    import numpy as np
    steps = round((stop - start) / step)
    if steps < 1 or abs(steps * step - (stop - start)) > 1e-9 * max(1.0, abs(stop)):
        raise ValueError(f"ecos: stop - start ({stop - start!r} s) must be a positive multiple of the step "
                         f"({step!r} s)")
    names = ssp_parameter_set_names(ssp)
    if parameter_set is None:
        if len(names) != 1:
            raise ValueError(f"ecos: {ssp} has parameter sets {names}: name the one to apply")
        parameter_set = names[0]
    elif parameter_set not in names:
        raise ValueError(f"ecos: {ssp} has no parameter set {parameter_set!r} (it has {names})")
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.lib import EcosLib
    ids = [f"{slave}::{var}" for slave, var in variables]
    wall0 = time.perf_counter()
    with EcosSimulation(step_size=step, ssp_path=str(ssp)) as sim:
        if not sim.init(start_time=start, parameter_set=parameter_set):
            raise RuntimeError(f"ecos: initialization failed: {EcosLib.get_last_error()}")
        t = [sim.get_time()]
        rows = [[sim.get_real(i) for i in ids]]
        for _ in range(steps):
            t.append(sim.step(1))
            rows.append([sim.get_real(i) for i in ids])
        sim.terminate()
    wall = time.perf_counter() - wall0
    data = np.array(rows, dtype=float)
    return ThirdPartyRun(np.array(t), {key: data[:, j] for j, key in enumerate(variables)}, steps, wall)
