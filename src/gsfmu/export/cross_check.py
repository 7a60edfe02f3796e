"""FMI cross-check folders: per FMU its reference run (the lean build of the FMU, inputs,
reference outputs, options, ReadMe) and FMPy's results as an importer's."""
from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

from gsfmu.cosim.wiring import MODELS, connections
from gsfmu.export.values import TOOL, scenario_parameters
from gsfmu.fmu.build.build import without_runtime
from gsfmu.formats import exact

XC_STEP = 0.02               # s, communication step of the cross-check reference runs
XC_STOP = 50.0               # s, cross-check runs: straight run + the first 10 s of the turn
XC_OUTPUTS = {               # <= 10 "important" variables per FMU (cross-check rules)
    "AuvPlant": ("p.x", "p.y", "p.z", "lambda.phi", "lambda.theta", "lambda.psi", "nu.u", "nu.r"),
    "GainScheduledController": ("cmd.delta_d", "cmd.delta_b", "cmd.delta_s", "cmd.delta_r", "cmd.n"),
    "TrajectoryReference": ("ref.p.x", "ref.p.y", "ref.p.z", "ref.psi", "ref.yaw_rate", "ref.yaw_integral",
                            "ref.eta.speed", "ref.eta.yaw_rate", "ref.eta.gamma"),
}
XC_IMPORTER = "FMPy"         # the importing tool of the cross-check results export writes


def _write_csv(path: Path, names, t, columns) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, quoting=csv.QUOTE_NONE, escapechar="\\")
        fh.write(",".join(['"time"'] + [f'"{n}"' for n in names]) + "\n")
        for i in range(len(t)):
            w.writerow([exact(t[i])] + [exact(col[i]) for col in columns])


def cross_check_run(scenario, fmus: dict, step: float = XC_STEP, stop: float = XC_STOP):
    """Closed-loop run (gsfmu master, Jacobi, fixed ``step``) over [0, ``stop``]: returns
    (t, {slave: {variable: values}}) of every connected variable and the recorded outputs,
    sampled at the communication points.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    fmus : dict of str to path
        FMU files by model name.
    step : float
        Communication step, s.
    stop : float
        Stop time, s (at most the scenario's).

    Returns
    -------
    t : (n,) array
        Communication points, s.
    signals : dict of str to dict of str to (n,) array
        {slave: {variable: values}}, in the variables' units.
    """
    import numpy as np

    from gsfmu.cosim.run import run
    variables = sorted({(c.src, c.src_var) for c in connections()} | {(s, v) for s, m in MODELS.items()
                                                                       for v in XC_OUTPUTS[m]})
    sc = dataclasses.replace(scenario, stop_time=min(stop, scenario.stop_time))
    master = dataclasses.replace(scenario.master, mode="fixed", step=step)
    result = run(sc, fmus, master, progress=False, scheme="jacobi", recorded=variables)
    if result.error is not None:
        raise result.error
    rec = result.recorder
    data = rec.array()
    out: dict = {s: {} for s in MODELS}
    for j, (s, var) in enumerate(variables):
        out[s][var] = data[:, j]
    return np.array(rec.t), out


def write_cross_check(out_dir, scenario, fmus: dict, version: str, step: float = XC_STEP,
                      stop: float = XC_STOP, params: dict | None = None) -> list[Path]:
    """The cross-check tree ``out_dir/fmus/2.0/cs/linux64/gsfmu/VERSION/MODEL/``; returns the
    model folders.  ``params``: :func:`scenario_parameters`, when the caller has them.

    Parameters
    ----------
    out_dir : str or path-like
        Root of the cross-check tree.
    scenario : Scenario
        The scenario.
    fmus : dict of str to path
        FMU files by model name.
    version : str
        gsfmu version (a folder name).
    step : float
        Communication step, s.
    stop : float
        Stop time, s.
    params : dict, optional
        The FMU parameters per slave.

    Returns
    -------
    list of Path
    """
    t, sig = cross_check_run(scenario, fmus, step, stop)
    conns = connections()
    params = params or scenario_parameters(scenario)
    stop = float(t[-1])
    folders = []
    for slave, model in MODELS.items():
        d = Path(out_dir) / "fmus" / "2.0" / "cs" / "linux64" / TOOL / version / model
        d.mkdir(parents=True, exist_ok=True)
        without_runtime(fmus[model], d / f"{model}.fmu")      # the rules' 10 MB limit: the lean build
        outs = XC_OUTPUTS[model]
        _write_csv(d / f"{model}_ref.csv", outs, t, [sig[slave][v] for v in outs])
        inputs = [(c.dst_var, sig[c.src][c.src_var]) for c in conns if c.dst == slave]
        if inputs:
            _write_csv(d / f"{model}_in.csv", [n for n, _ in inputs], t, [col for _, col in inputs])
        (d / f"{model}_ref.opt").write_text(
            f"StartTime, 0.0\nStopTime, {stop!r}\nStepSize, {step!r}\nRelTol, 1e-6\n")
        (d / "ReadMe.md").write_text(_cross_check_readme(model, scenario, params[slave], bool(inputs), step, stop))
        folders.append(d)
    return folders


def _python_literal(value) -> str:
    """A parameter value as the Python literal to pass in fmpy's ``start_values`` (numpy
    scalars as the plain bool/int/float they hold)."""
    import numpy as np
    if isinstance(value, (bool, np.bool_)):
        return repr(bool(value))
    if isinstance(value, (int, np.integer)):
        return repr(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return repr(str(value))


def _cross_check_readme(model, scenario, params, has_inputs, step, stop) -> str:
    lines = [f"# {model}.fmu ({TOOL} cross-check)", "",
             "FMI 2.0 co-simulation, linux64 (x86_64, glibc).  The cross-check rules limit an FMU to 10 MB, so this",
             "is the lean build of the FMU (`gsfmu build --runtime host`): it runs in a Python host (CPython",
             "3.10-3.13 with numpy, e.g. FMPy), or in a C host that can load a shared libpython (see its",
             "modelDescription).  The self-contained build, which needs no Python at all, is in the export's",
             "`fmus/` folder and in the SSP.", "",
             f"Experiment: StartTime 0, StopTime {stop:g} s, fixed communication step {step:g} s "
             f"({model}_ref.opt).",
             f"`{model}_ref.csv` holds the FMU's outputs at every communication point of a closed-loop",
             f"run of the scenario `{scenario.name}` (the first {stop:g} s) with the gsfmu fmpy master in",
             "Jacobi mode (each FMU steps from the other FMUs' outputs at t_k)."]
    if has_inputs:
        lines += ["", f"`{model}_in.csv` holds the inputs the FMU received at every communication point t_k",
                  "(the connected outputs of the other FMUs at t_k), to be set before the doStep from t_k",
                  "(the rows fall exactly on the communication points, so linear interpolation gives the",
                  "same values)."]
    else:
        lines += ["", "The FMU has no inputs, so there is no `_in.csv`."]
    lines += ["", "Parameters to set before the end of initialization (the scenario's values):", "",
              "| parameter | value |", "|---|---|"]
    lines += [f"| `{k}` | `{_python_literal(v)}` |" for k, v in params.items()]
    lines += ["", "Simulate with e.g. FMPy (what `gsfmu export` does for the results under `results/`):", "",
              "```python", *_fmpy_call(model, has_inputs, step, stop, "{...the table above...}"), "```", ""]
    return "\n".join(lines)


def _fmpy_call(model, has_inputs, step, stop, start_values) -> list[str]:
    """The lines of Python that simulate one cross-check FMU alone with FMPy."""
    return ["import fmpy, numpy as np",
            f"inp = np.genfromtxt('{model}_in.csv', delimiter=',', names=True, deletechars='')" if has_inputs
            else "inp = None",
            f"res = fmpy.simulate_fmu('{model}.fmu', stop_time={stop!r}, output_interval={step!r},",
            f"                        start_values={start_values}, input=inp)"]


def simulate_cross_check_model(model_dir, start_values: dict):
    """Simulate one cross-check FMU alone with FMPy (``fmpy.simulate_fmu``) as its folder
    says: the ``_ref.opt`` experiment, the ``_in.csv`` inputs (if any), ``start_values``
    (the ReadMe's parameters); returns (result, reference, experiment): the structured
    arrays of the result (the ``_ref.csv`` columns) and of ``_ref.csv``, and ``_ref.opt``.

    Parameters
    ----------
    model_dir : str or path-like
        A model folder of :func:`write_cross_check`.
    start_values : dict
        FMU parameter values by name.

    Returns
    -------
    result : structured array
    reference : structured array
    experiment : dict
    """
    import fmpy
    import numpy as np
    from fmpy.util import read_ref_opt_file
    d = Path(model_dir)
    model = d.name
    opt = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    ref = np.genfromtxt(d / f"{model}_ref.csv", delimiter=",", names=True, deletechars="")
    inp = d / f"{model}_in.csv"
    inputs = np.genfromtxt(inp, delimiter=",", names=True, deletechars="") if inp.exists() else None
    res = fmpy.simulate_fmu(str(d / f"{model}.fmu"), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                            output_interval=opt["StepSize"], start_values=start_values, input=inputs,
                            output=list(ref.dtype.names[1:]))
    return res, ref, opt


def write_cross_check_results(out_dir, model_dirs, params: dict, version: str) -> list[Path]:
    """The importer side of the cross-check tree: FMPy's results for our FMUs,
    ``out_dir/results/2.0/cs/linux64/FMPy/FMPY_VERSION/gsfmu/VERSION/MODEL/`` with
    ``MODEL_out.csv`` (:func:`simulate_cross_check_model`), ``ReadMe.md`` and ``passed``
    (the result lies in the cross-check rules' band around ``MODEL_ref.csv``,
    ``fmpy.cross_check.validate_result``) or ``failed`` (it does not; the ReadMe says why).
    Returns the result folders.

    Parameters
    ----------
    out_dir : str or path-like
        Root of the cross-check tree.
    model_dirs : iterable of path-like
        As from :func:`write_cross_check`.
    params : dict
        The FMU parameters per slave.
    version : str
        gsfmu version (a folder name).

    Returns
    -------
    list of Path
    """
    import fmpy
    import numpy as np
    from fmpy.cross_check import validate_result
    folders = []
    for model_dir in model_dirs:
        model = Path(model_dir).name
        slave = next(s for s, m in MODELS.items() if m == model)
        res, ref, opt = simulate_cross_check_model(model_dir, params[slave])
        d = Path(out_dir) / "results" / "2.0" / "cs" / "linux64" / XC_IMPORTER / fmpy.__version__ / TOOL / version / model
        d.mkdir(parents=True, exist_ok=True)
        names = list(ref.dtype.names[1:])
        _write_csv(d / f"{model}_out.csv", names, res["time"], [res[n] for n in names])
        problem = validate_result(res, ref, opt["StartTime"], opt["StopTime"])
        same_grid = (len(res) == len(ref) and  # FMPy's clock drifts by ~1e-12 s from the reference's
                     float(np.max(np.abs(res["time"] - ref["time"]))) <= 1e-9 * max(1.0, opt["StopTime"]))
        worst = max(float(np.max(np.abs(res[n] - ref[n]))) for n in names) if same_grid else None
        for verdict in ("passed", "failed"):
            (d / verdict).unlink(missing_ok=True)
        (d / ("passed" if problem is None else "failed")).write_text("")
        has_inputs = (Path(model_dir) / f"{model}_in.csv").exists()
        inputs = f"the inputs of `{model}_in.csv`" if has_inputs else "no inputs (the FMU has none)"
        lines = [f"# {model}.fmu imported by {XC_IMPORTER} {fmpy.__version__}", "",
                 f"Written by `{TOOL} export`: {XC_IMPORTER} simulated the FMU alone with the experiment of",
                 f"`{model}_ref.opt`, {inputs} and the parameters listed in the exporter's",
                 f"`ReadMe.md` (`fmus/2.0/cs/linux64/{TOOL}/{version}/{model}/`):", "",
                 "```python", *_fmpy_call(model, has_inputs, opt["StepSize"], opt["StopTime"],
                                          "{...the exporter's ReadMe table...}"), "```",
                 "", f"Result: `{model}_out.csv` (the `_ref.csv` columns at every communication point).",
                 "Verdict (fmpy.cross_check.validate_result, the cross-check rules' band): "
                 + ("passed." if problem is None else f"failed: {problem}")]
        if worst is not None:
            lines.append(f"Largest difference from `{model}_ref.csv` in any column: {worst:.2g}.")
        (d / "ReadMe.md").write_text("\n".join(lines) + "\n")
        folders.append(d)
    return folders


# --------------------------------------------------------------------------- all of it
