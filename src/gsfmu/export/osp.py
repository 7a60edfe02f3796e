"""Open Simulation Platform (libcosim) files: ``OspSystemStructure.xml`` for the fixed-step
and the ECCO algorithms, with ECCO's settings and power bonds."""
from __future__ import annotations

from dataclasses import dataclass
from xml.etree import ElementTree as ET

from gsfmu.cosim.wiring import MODELS, connections
from gsfmu.export.values import FIXED_STEP, ExportError, _typed
from gsfmu.formats import exact, fmi_text

OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"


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
    safety_factor: float = 0.8            # of the PI step controller
    step_size: float = 0.01               # s, initial step
    min_step_size: float = 1e-3           # s
    max_step_size: float = 0.02           # s
    min_change_rate: float = 0.2          # smallest step ratio per step
    max_change_rate: float = 1.5          # largest step ratio per step
    p_gain: float = 0.2                   # proportional gain of the step controller
    i_gain: float = 0.15                  # integral gain of the step controller
    rel_tolerance: float = 1e-4           # relative, of the power residual
    abs_tolerance: float = 1.0            # m/s x rpm x s, of the power residual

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


def osp_system_structure(params: dict, types: dict, sources: dict, algorithm: str = "fixedStep",
                         step: float = FIXED_STEP, ecco: EccoSettings = ECCO, start_time: float = 0.0) -> bytes:
    """``OspSystemStructure.xml`` for libcosim; ``sources``: slave -> FMU path relative to
    the file; ``algorithm`` "fixedStep" or "ecco" (with :data:`POWER_BONDS`).

    Parameters
    ----------
    params : dict
        FMU parameter values per slave.
    types : dict
        {slave: {variable: FMI type}}.
    sources : dict of str to str
        FMU path per slave, relative to the file.
    algorithm : {"fixedStep", "ecco"}
        libcosim's algorithm.
    step : float
        Fixed step, s.
    ecco : EccoSettings
        ECCO parameters (``algorithm="ecco"``).
    start_time : float
        s.

    Returns
    -------
    bytes
        The XML document.
    """
    if algorithm not in ("fixedStep", "ecco"):
        raise ExportError(f"algorithm must be 'fixedStep' or 'ecco', got {algorithm!r}")
    ET.register_namespace("", OSP_NS)
    q = lambda tag: f"{{{OSP_NS}}}{tag}"                                        # noqa: E731
    root = ET.Element(q("OspSystemStructure"), version="0.1")
    ET.SubElement(root, q("StartTime")).text = exact(start_time)
    ET.SubElement(root, q("BaseStepSize")).text = exact(step if algorithm == "fixedStep" else ecco.step_size)
    ET.SubElement(root, q("Algorithm")).text = algorithm
    sims = ET.SubElement(root, q("Simulators"))
    for slave in MODELS:
        sim = ET.SubElement(sims, q("Simulator"), name=slave, source=str(sources[slave]))
        if algorithm == "fixedStep":
            sim.set("stepSize", exact(step))
        typed = _typed(params[slave], types[slave], slave)
        if typed:
            ivs = ET.SubElement(sim, q("InitialValues"))
            for name, typ, value in typed:
                iv = ET.SubElement(ivs, q("InitialValue"), variable=name)
                ET.SubElement(iv, q(typ), value=fmi_text(typ, value))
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
            ET.SubElement(cfg, q(tag)).text = exact(value)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# --------------------------------------------------------------------------- SSP
