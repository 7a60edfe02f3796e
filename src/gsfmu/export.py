"""``gsfmu export``: files with which third-party tools run the scenario's FMUs.

For one scenario this writes, into ``OUT`` (default ``dist/NAME``):

- ``NAME.ssp``: an SSP 1.0 archive, ``SystemStructure.ssd`` plus the three FMUs under
  ``resources/``.  The SSD holds the connections of :func:`gsfmu.cosim.connections`, the
  scenario's parameters as inline ``ssd:ParameterBinding``s (segment table into
  TrajectoryReference, initial state and current into AuvPlant, initial commands and
  settings into GainScheduledController) and, in the default experiment, the OSP
  annotation for libcosim's fixed-step algorithm.  The three components' bindings are
  one parameter set, ``ssv:ParameterSet name="NAME"`` in each: ecos groups an SSD's
  parameter sets by name across components and applies the one named at
  ``init(parameter_set=NAME)`` (``ecos simulate --parameterSet NAME``), so one name is
  all of the scenario (:func:`run_ecos`); libcosim applies each component's first set
  whatever its name.
- ``fmus/``: the three FMUs, and ``osp/fixed/OspSystemStructure.xml`` (libcosim fixed step)
  and ``osp/ecco/OspSystemStructure.xml`` (libcosim's ECCO variable step, with power bonds
  and working ECCO parameters, see :data:`ECCO`), which refer to ``../../fmus/``.
- ``cross-check/``: one folder per FMU laid out by the FMI cross-check rules
  (``fmus/2.0/cs/linux64/gsfmu/VERSION/MODEL/`` with ``MODEL.fmu`` (the lean build of the
  FMU, :func:`gsfmu.fmu.build.without_runtime`: the rules limit an FMU to 10 MB), ``MODEL_ref.csv``,
  ``MODEL_in.csv`` (FMUs with inputs), ``MODEL_ref.opt`` and ``ReadMe.md``).  Each FMU's
  inputs and reference results are taken from a closed-loop run of the scenario with the
  gsfmu master (Jacobi, fixed step :data:`XC_STEP` over the first :data:`XC_STOP` s: every
  FMU steps from the others' outputs at t_k), so an importer that drives one FMU alone with
  ``MODEL_in.csv`` (the row at t_k set before the doStep from t_k) reproduces
  ``MODEL_ref.csv``.  And the importer side, FMPy's results for these FMUs
  (``results/2.0/cs/linux64/FMPy/FMPY_VERSION/gsfmu/VERSION/MODEL/``: ``MODEL_out.csv``,
  ``passed`` or ``failed``, ``ReadMe.md``), so that ``python -m
  fmpy.cross_check.validate_vendor_repo cross-check`` validates results too.

Every file is written with mode :data:`FILE_MODE` (0644), the SSP's members too: the FMUs
and the tools that load them may run under another user.

Coupling schemes: libcosim's fixed-step algorithm is Jacobi (every FMU steps from the
outputs at t_k; the plant is driven by the command computed at t_(k-1)); the gsfmu master
is Gauss-Seidel by default (``gsfmu.master.Execution(..., scheme="jacobi")`` matches
libcosim).  ECCO is Jacobi with a step size controlled from the power bonds.

Power bonds (ECCO): a bond pairs an output and an input of one FMU with an input and an
output of another, and ECCO's error indicator is the mismatch of the two "powers"
``y_a u_a`` and ``y_b u_b`` over a step (Sadjina & Pedersen 2020).  The AUV's plant and
controller exchange signals, not physical power, so there is no true power port; the bond
``plant.nu.u`` (surge velocity, to the controller) with ``controller.cmd.n`` (propeller
speed, to the plant) is used: its "power" u n is what the propeller does to the vehicle
(thrust ~ n^2 at a given advance ratio), it is large and smooth in quiet flight and changes
at every manoeuvre (the speed drops in turns and the propeller answers), so the mismatch of
u n over a step measures how fast the coupled signals move.  libcosim sums the powers of all
bonds before comparing them, so bonds with other units (rudder x yaw rate, about 1e-6 of
it) would add nothing and are left out; the lateral dynamics are covered by the maximum
step instead (:class:`EccoSettings`).

libcosim's ECCO algorithm, unlike its fixed-step one, transfers no values after the FMUs
leave Initialization Mode: the first step's inputs are the outputs read in Initialization
Mode, which is why the FMUs compute their outputs there (``GsfmuSlave._initial_outputs``).
"""
from __future__ import annotations

import csv
import math
import os
import shutil
import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from .cosim import MODELS, connections, parameters, prepare
from .fmu.build import without_runtime
TOOL = "gsfmu"
FIXED_STEP = 0.01            # s, the fixed communication step of the SSD and the fixed OSP file
XC_STEP = 0.02               # s, communication step of the cross-check reference runs
XC_STOP = 50.0               # s, cross-check runs: straight run + the first 10 s of the turn
XC_OUTPUTS = {               # <= 10 "important" variables per FMU (cross-check rules)
    "AuvPlant": ("p.x", "p.y", "p.z", "lambda.phi", "lambda.theta", "lambda.psi", "nu.u", "nu.r"),
    "GainScheduledController": ("cmd.delta_d", "cmd.delta_b", "cmd.delta_s", "cmd.delta_r", "cmd.n"),
    "TrajectoryReference": ("ref.p.x", "ref.p.y", "ref.p.z", "ref.psi", "ref.yaw_rate", "ref.yaw_integral",
                            "ref.eta.speed", "ref.eta.yaw_rate", "ref.eta.gamma"),
}

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_SSD_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
FILE_MODE = 0o644            # of every file export writes (also inside the SSP): any user and host can read it
XC_IMPORTER = "FMPy"         # the importing tool of the cross-check results export writes


@dataclass(frozen=True)
class EccoSettings:
    """libcosim ECCO parameters (``EccoConfiguration``), SI, tuned on the S-manoeuvre
    (libcosimpy 0.0.6; docs/interop.md):

    - change rate 0.2 .. 1.5: libcosimpy's ``EccoParams()`` defaults (0.01 .. 0.2) can only
      shrink the step, down to the minimum at every step;
    - ``abs_tolerance`` 1 (unit of the energy residual: m/s x rpm x s): with the surge bond the
      step follows the absolute tolerance (``rel_tolerance`` 1e-4 vs 1e-1 changed the step
      count by < 1 %); 1e-4 held the step at the 1 ms minimum through every manoeuvre
      (~130000 steps);
    - steps 1 ms .. 20 ms: the surge bond does not see the lateral manoeuvres, so the maximum
      step bounds the coupling error there (with 0.1 s the vehicle drifted 22 cm from the
      fixed 10 ms Jacobi trajectory in the port helix; with 20 ms, < 3 cm and ~12000 steps
      against 20000 at fixed 10 ms).  On a trim the bond's powers match exactly and ECCO
      keeps the step it has."""
    safety_factor: float = 0.8
    step_size: float = 0.01
    min_step_size: float = 1e-3
    max_step_size: float = 0.02
    min_change_rate: float = 0.2
    max_change_rate: float = 1.5
    p_gain: float = 0.2
    i_gain: float = 0.15
    rel_tolerance: float = 1e-4
    abs_tolerance: float = 1.0

    def osp_elements(self):
        return (("SafetyFactor", self.safety_factor), ("StepSize", self.step_size),
                ("MinimumStepSize", self.min_step_size), ("MaximumStepSize", self.max_step_size),
                ("MinimumChangeRate", self.min_change_rate), ("MaximumChangeRate", self.max_change_rate),
                ("ProportionalGain", self.p_gain), ("IntegralGain", self.i_gain),
                ("RelativeTolerance", self.rel_tolerance), ("AbsoluteTolerance", self.abs_tolerance))


ECCO = EccoSettings()
# (bond name, (output slave, output variable), (input slave, input variable)) x 2
POWER_BONDS = (("surge", ((("plant", "nu.u"), ("controller", "nu.u")),
                          (("controller", "cmd.n"), ("plant", "cmd.n")))),)


class ExportError(ValueError):
    """A problem with the export's inputs, naming what is wrong."""


# --------------------------------------------------------------------------- parameters

def variable_types(fmu_path) -> dict[str, str]:
    """{variable name: type} from an FMU's modelDescription.xml."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu_path))
    return {v.name: v.type for v in md.modelVariables}


def scenario_parameters(scenario) -> dict[str, dict]:
    """The scenario's FMU parameters per slave name ("plant", "controller", "reference"),
    exactly those :func:`gsfmu.cosim.run` sets."""
    import dataclasses
    return parameters(prepare(scenario), dataclasses.asdict(scenario.master))


def _typed(params: dict, types: dict, slave: str) -> list[tuple[str, str, object]]:
    out = []
    for name, value in params.items():
        if name not in types:
            raise ExportError(f"{MODELS[slave]}.fmu has no variable '{name}' (FMUs older than the scenario "
                              "parameters? rebuild them with gsfmu build)")
        out.append((name, types[name], value))
    return out


def _value_text(typ: str, value) -> str:
    if typ == "Real":
        return repr(float(value))
    if typ == "Integer":
        return str(int(value))
    if typ == "Boolean":
        return "true" if value else "false"
    return str(value)


# --------------------------------------------------------------------------- OSP

def osp_system_structure(params: dict, types: dict, sources: dict, algorithm: str = "fixedStep",
                         step: float = FIXED_STEP, ecco: EccoSettings = ECCO, start_time: float = 0.0) -> bytes:
    """``OspSystemStructure.xml`` for libcosim; ``sources``: slave -> FMU path relative to
    the file; ``algorithm`` "fixedStep" or "ecco" (with :data:`POWER_BONDS`)."""
    if algorithm not in ("fixedStep", "ecco"):
        raise ExportError(f"algorithm must be 'fixedStep' or 'ecco', got {algorithm!r}")
    ET.register_namespace("", OSP_NS)
    q = lambda tag: f"{{{OSP_NS}}}{tag}"                                        # noqa: E731
    root = ET.Element(q("OspSystemStructure"), version="0.1")
    ET.SubElement(root, q("StartTime")).text = repr(float(start_time))
    ET.SubElement(root, q("BaseStepSize")).text = repr(float(step if algorithm == "fixedStep" else ecco.step_size))
    ET.SubElement(root, q("Algorithm")).text = algorithm
    sims = ET.SubElement(root, q("Simulators"))
    for slave in MODELS:
        sim = ET.SubElement(sims, q("Simulator"), name=slave, source=str(sources[slave]))
        if algorithm == "fixedStep":
            sim.set("stepSize", repr(float(step)))
        typed = _typed(params[slave], types[slave], slave)
        if typed:
            ivs = ET.SubElement(sim, q("InitialValues"))
            for name, typ, value in typed:
                iv = ET.SubElement(ivs, q("InitialValue"), variable=name)
                ET.SubElement(iv, q(typ), value=_value_text(typ, value))
    conns = ET.SubElement(root, q("Connections"))
    bonded = {}
    if algorithm == "ecco":
        for bond, pairs in POWER_BONDS:
            for (src, dst) in pairs:
                bonded[(src, dst)] = bond
    for c in connections():
        key = ((c.src, c.src_var), (c.dst, c.dst_var))
        vc = ET.SubElement(conns, q("VariableConnection"))
        ET.SubElement(vc, q("Variable"), simulator=c.src, name=c.src_var)
        ET.SubElement(vc, q("Variable"), simulator=c.dst, name=c.dst_var)
        if key in bonded:
            vc.set("powerBond", bonded[key])
            vc[0].set("causality", "output")
            vc[1].set("causality", "input")
    if algorithm == "ecco":
        cfg = ET.SubElement(root, q("EccoConfiguration"))
        for tag, value in ecco.osp_elements():
            ET.SubElement(cfg, q(tag)).text = repr(float(value))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# --------------------------------------------------------------------------- SSP

def system_structure_description(name: str, params: dict, types: dict, sources: dict,
                                 step: float = FIXED_STEP, start_time: float = 0.0,
                                 stop_time: float | None = None, description: str = "") -> bytes:
    """``SystemStructure.ssd`` (SSP 1.0) with connectors, inline parameter bindings (all in
    one parameter set named ``name``, see the module docstring), the connections and a
    default experiment carrying libcosim's fixed-step annotation."""
    for prefix, ns in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS), ("osp", OSP_SSD_NS)):
        ET.register_namespace(prefix, ns)
    d = lambda tag: f"{{{SSD_NS}}}{tag}"                                        # noqa: E731
    c = lambda tag: f"{{{SSC_NS}}}{tag}"                                        # noqa: E731
    v = lambda tag: f"{{{SSV_NS}}}{tag}"                                        # noqa: E731
    root = ET.Element(d("SystemStructureDescription"), version="1.0", name=name, generationTool=TOOL)
    if description:
        root.set("description", " ".join(description.split()))
    system = ET.SubElement(root, d("System"), name=name)
    elements = ET.SubElement(system, d("Elements"))
    conns = connections()
    kinds: dict = {s: {} for s in MODELS}
    for cn in conns:
        kinds[cn.src][cn.src_var] = "output"
        kinds[cn.dst][cn.dst_var] = "input"
    for slave in MODELS:
        comp = ET.SubElement(elements, d("Component"), name=slave, source=str(sources[slave]),
                             type="application/x-fmu-sharedlibrary")
        connectors = ET.SubElement(comp, d("Connectors"))
        typed = _typed(params[slave], types[slave], slave)
        entries = [(n, k, types[slave][n]) for n, k in kinds[slave].items()]
        entries += [(n, "parameter", typ) for n, typ, _ in typed]
        for n, kind, typ in entries:
            conn = ET.SubElement(connectors, d("Connector"), name=n, kind=kind)
            ET.SubElement(conn, c(typ))
        if typed:
            bindings = ET.SubElement(comp, d("ParameterBindings"))
            values = ET.SubElement(ET.SubElement(bindings, d("ParameterBinding")), d("ParameterValues"))
            pset = ET.SubElement(values, v("ParameterSet"), version="1.0", name=name)
            plist = ET.SubElement(pset, v("Parameters"))
            for n, typ, value in typed:
                p = ET.SubElement(plist, v("Parameter"), name=n)
                ET.SubElement(p, v(typ), value=_value_text(typ, value))
    cs = ET.SubElement(system, d("Connections"))
    for cn in conns:
        ET.SubElement(cs, d("Connection"), startElement=cn.src, startConnector=cn.src_var,
                      endElement=cn.dst, endConnector=cn.dst_var)
    exp = ET.SubElement(root, d("DefaultExperiment"), startTime=repr(float(start_time)))
    if stop_time is not None:
        exp.set("stopTime", repr(float(stop_time)))
    ann = ET.SubElement(ET.SubElement(exp, d("Annotations")), c("Annotation"), type="com.opensimulationplatform")
    alg = ET.SubElement(ann, f"{{{OSP_SSD_NS}}}Algorithm")
    ET.SubElement(alg, f"{{{OSP_SSD_NS}}}FixedStepAlgorithm", baseStepSize=repr(float(step)))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_ssp(path, ssd: bytes, fmus: dict) -> Path:
    """The SSP archive: ``SystemStructure.ssd`` + ``resources/MODEL.fmu``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(_zip_member("SystemStructure.ssd"), ssd)
        for model in MODELS.values():
            z.writestr(_zip_member(f"resources/{model}.fmu"), Path(fmus[model]).read_bytes())
    return path


def _zip_member(name: str) -> zipfile.ZipInfo:
    """A deflated archive member that unzips with :data:`FILE_MODE` (``writestr`` with a bare
    name gives 0600, ``write`` the source file's mode)."""
    import time
    info = zipfile.ZipInfo(name, date_time=time.localtime()[:6])
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (stat.S_IFREG | FILE_MODE) << 16
    return info


# --------------------------------------------------------------------------- validation

def ssp_schema():
    """An lxml XMLSchema of SSP 1.0 (the XSDs shipped with fmpy) that also checks the inline
    ``ssv:ParameterSet``s (the SSD schema admits them as lax ``xs:any`` content)."""
    import fmpy
    from lxml import etree
    folder = Path(fmpy.__file__).parent / "ssp" / "schema"
    driver = f"""<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema">
  <xs:import namespace="{SSD_NS}" schemaLocation="{(folder / 'SystemStructureDescription.xsd').as_uri()}"/>
  <xs:import namespace="{SSV_NS}" schemaLocation="{(folder / 'SystemStructureParameterValues.xsd').as_uri()}"/>
</xs:schema>"""
    return etree.XMLSchema(etree.fromstring(driver.encode(), base_url=folder.as_uri() + "/"))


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


# --------------------------------------------------------------------------- cross-check

def _fmt(x: float) -> str:
    return repr(float(x))


def _write_csv(path: Path, names, t, columns) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, quoting=csv.QUOTE_NONE, escapechar="\\")
        fh.write(",".join(['"time"'] + [f'"{n}"' for n in names]) + "\n")
        for i in range(len(t)):
            w.writerow([_fmt(t[i])] + [_fmt(col[i]) for col in columns])


def cross_check_run(scenario, fmus: dict, step: float = XC_STEP, stop: float = XC_STOP):
    """Closed-loop run (gsfmu master, Jacobi, fixed ``step``) over [0, ``stop``]: returns
    (t, {slave: {variable: values}}) of every connected variable and the recorded outputs,
    sampled at the communication points."""
    import dataclasses

    import numpy as np

    from .cosim import run
    variables = sorted({(c.src, c.src_var) for c in connections()} | {(s, v) for s, m in MODELS.items()
                                                                       for v in XC_OUTPUTS[m]})
    sc = dataclasses.replace(scenario, stop_time=min(stop, scenario.stop_time))
    master = dict(dataclasses.asdict(scenario.master), mode="fixed", step=step)
    _, rec, _, error = run(sc, fmus, master, progress=False, scheme="jacobi", recorded=variables)
    if error is not None:
        raise error
    data = rec.array()
    out: dict = {s: {} for s in MODELS}
    for j, (s, var) in enumerate(variables):
        out[s][var] = data[:, j]
    return np.array(rec.t), out


def write_cross_check(out_dir, scenario, fmus: dict, version: str, step: float = XC_STEP,
                      stop: float = XC_STOP, params: dict | None = None) -> list[Path]:
    """The cross-check tree ``out_dir/fmus/2.0/cs/linux64/gsfmu/VERSION/MODEL/``; returns the
    model folders.  ``params``: :func:`scenario_parameters`, when the caller has them."""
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
    arrays of the result (the ``_ref.csv`` columns) and of ``_ref.csv``, and ``_ref.opt``."""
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
    Returns the result folders."""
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


# --------------------------------------------------------------------------- the largest step

def h_max_floor(params: dict, fmus: dict) -> float | None:
    """The smallest h_max (s) of the gain table the controller will use (the file named by
    its ``gain_table`` parameter, else the one embedded in the controller FMU) for the
    coupling it is set to (``max_step.coupling``); None if the table has none (version 1).
    Every step a third-party master takes must stay at or below it: the controller refuses
    longer ones (``max_step``, fmi2Discard)."""
    import json

    from .schedule import GainTable
    ctl = params["controller"]
    coupling = ctl.get("max_step.coupling", "extrapolated")
    if ctl.get("gain_table"):
        table = GainTable.load(ctl["gain_table"])
    else:
        with zipfile.ZipFile(fmus[MODELS["controller"]]) as zf:
            table = GainTable.from_dict(json.loads(zf.read("resources/gain_table.json")))
    try:
        return float(table.h_max_grid(coupling).min())
    except ValueError:
        return None


def check_steps_below_h_max(params: dict, fmus: dict, steps: dict) -> None:
    """ExportError naming the first of ``steps`` ({what: seconds}) above :func:`h_max_floor`."""
    floor = h_max_floor(params, fmus)
    for what, h in steps.items():
        if floor is not None and h > floor:
            raise ExportError(f"{what} is {h:g} s, above the controller's max_step: the gain table's smallest "
                              f"h_max is {floor:.4g} s for coupling {params['controller'].get('max_step.coupling')!r} "
                              f"(the sampled loop is not stable with margin beyond it, and the controller refuses "
                              f"such steps); use a step <= {floor:.4g} s")


# --------------------------------------------------------------------------- all of it

def export(scenario, fmus: dict, out_dir, step: float = FIXED_STEP, cross_check: bool = True) -> dict:
    """Write everything for ``scenario`` into ``out_dir``; returns {what: path}."""
    from . import __version__ as version
    for model in MODELS.values():
        if not Path(fmus[model]).is_file():
            raise ExportError(f"no FMU at {fmus[model]} (gsfmu build)")
    if not (math.isfinite(step) and step > 0):
        raise ExportError(f"step must be > 0, got {step!r}")
    params = scenario_parameters(scenario)
    check_steps_below_h_max(params, fmus, {"the fixed step (SSD, osp/fixed)": step,
                                           "ECCO's MaximumStepSize (osp/ecco)": ECCO.max_step_size})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    types = {s: variable_types(fmus[m]) for s, m in MODELS.items()}
    written: dict = {}
    ssd = system_structure_description(scenario.name, params, types,
                                       {s: f"resources/{m}.fmu" for s, m in MODELS.items()}, step=step,
                                       stop_time=scenario.stop_time, description=scenario.description)
    written["ssp"] = write_ssp(out / f"{scenario.name}.ssp", ssd, fmus)
    fdir = out / "fmus"
    fdir.mkdir(exist_ok=True)
    for model in MODELS.values():
        shutil.copyfile(fmus[model], fdir / f"{model}.fmu")
    rel = {s: f"../../fmus/{m}.fmu" for s, m in MODELS.items()}
    for key, algorithm in (("osp_fixed", "fixedStep"), ("osp_ecco", "ecco")):
        d = out / "osp" / ("fixed" if algorithm == "fixedStep" else "ecco")
        d.mkdir(parents=True, exist_ok=True)
        (d / "OspSystemStructure.xml").write_bytes(osp_system_structure(params, types, rel, algorithm, step))
        written[key] = d / "OspSystemStructure.xml"
    if cross_check:
        written["cross_check"] = out / "cross-check"
        written["cross_check_models"] = write_cross_check(out / "cross-check", scenario, fmus, version,
                                                          params=params)
        written["cross_check_results"] = write_cross_check_results(out / "cross-check",
                                                                   written["cross_check_models"], params, version)
    for top in (written["ssp"], fdir, out / "osp", out / "cross-check"):
        for f in [top] if top.is_file() else top.rglob("*"):
            if f.is_file():
                os.chmod(f, FILE_MODE)
    return written


# --------------------------------------------------------------------------- running the files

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
