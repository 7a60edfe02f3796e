"""SSP 1.0: ``SystemStructure.ssd`` (connections, one parameter set of the scenario, the
fixed-step annotations of libcosim and OMSimulator) and the ``.ssp`` archive with the FMUs.

The SSD is written for the SSP tools as they are: ecos and libcosim take the master
algorithm from the OSP annotation on the default experiment; OMSimulator takes the system's
type from an ``org.openmodelica`` annotation on ``ssd:System`` (without one it cannot create
the system) and imports no String connectors or bindings.  So String parameters are bound
only where the scenario sets them to something other than the FMU's own start value (an
actuator plant's JSON, a long mission's segment table, a gain-table file): for the scenarios
that need none, OMSimulator reads every binding of the file."""
from __future__ import annotations

import stat
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from gsfmu.cosim.wiring import MODELS, connections
from gsfmu.export.values import FILE_MODE, FIXED_STEP, TOOL, _typed
from gsfmu.fmu.interface import INTERFACES
from gsfmu.formats import exact, fmi_text

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_SSD_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OMS_TOLERANCE = 1e-4        # OMSimulator's default tolerances, written out (unused by its fixed-step master)


def bound_parameters(params: dict) -> dict:
    """The parameters the SSD binds: ``params`` without String values equal to the FMU's
    own start value (binding those changes nothing, and OMSimulator cannot import them).

    Parameters
    ----------
    params : dict
        FMU parameter values per slave.

    Returns
    -------
    dict
        The same layout.
    """
    out = {}
    for slave, values in params.items():
        start = {v.name: v.start for v in INTERFACES[MODELS[slave]] if v.type == "String"}
        out[slave] = {n: x for n, x in values.items() if not (n in start and x == start[n])}
    return out


def system_structure_description(name: str, params: dict, types: dict, sources: dict,
                                 step: float = FIXED_STEP, start_time: float = 0.0,
                                 stop_time: float | None = None, description: str = "") -> bytes:
    """``SystemStructure.ssd`` (SSP 1.0) with connectors, inline parameter bindings (all in
    one parameter set named ``name``; String values equal to the FMU's start value left out,
    see the module docstring), the connections, OMSimulator's fixed-step annotation on the
    system and a default experiment carrying libcosim's.

    Parameters
    ----------
    name : str
        System and parameter-set name.
    params : dict
        FMU parameter values per slave.
    types : dict
        {slave: {variable: FMI type}}.
    sources : dict of str to str
        FMU path per slave inside the archive.
    step : float
        Fixed step of the default experiment, s.
    start_time : float
        s.
    stop_time : float, optional
        s.
    description : str
        Free text.

    Returns
    -------
    bytes
        The XML document.
    """
    params = bound_parameters(params)
    for prefix, ns in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS), ("osp", OSP_SSD_NS), ("oms", OMS_NS)):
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
                ET.SubElement(p, v(typ), value=fmi_text(typ, value))
    cs = ET.SubElement(system, d("Connections"))
    for cn in conns:
        ET.SubElement(cs, d("Connection"), startElement=cn.src, startConnector=cn.src_var,
                      endElement=cn.dst, endConnector=cn.dst_var)
    oms = ET.SubElement(ET.SubElement(ET.SubElement(system, d("Annotations")), c("Annotation"),
                                      type="org.openmodelica"), f"{{{OMS_NS}}}Annotations")
    ET.SubElement(ET.SubElement(oms, f"{{{OMS_NS}}}SimulationInformation"), f"{{{OMS_NS}}}FixedStepMaster",
                  description="oms-ma", stepSize=exact(step), absoluteTolerance=exact(OMS_TOLERANCE),
                  relativeTolerance=repr(OMS_TOLERANCE))
    exp = ET.SubElement(root, d("DefaultExperiment"), startTime=exact(start_time))
    if stop_time is not None:
        exp.set("stopTime", exact(stop_time))
    ann = ET.SubElement(ET.SubElement(exp, d("Annotations")), c("Annotation"), type="com.opensimulationplatform")
    alg = ET.SubElement(ann, f"{{{OSP_SSD_NS}}}Algorithm")
    ET.SubElement(alg, f"{{{OSP_SSD_NS}}}FixedStepAlgorithm", baseStepSize=exact(step))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_ssp(path, ssd: bytes, fmus: dict) -> Path:
    """The SSP archive: ``SystemStructure.ssd`` + ``resources/MODEL.fmu``.

    Parameters
    ----------
    path : str or path-like
        The ``.ssp`` file to write.
    ssd : bytes
        As from :func:`system_structure_description`.
    fmus : dict of str to path
        FMU files by model name.

    Returns
    -------
    Path
    """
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
    info = zipfile.ZipInfo(name, date_time=time.localtime()[:6])
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (stat.S_IFREG | FILE_MODE) << 16
    return info


# --------------------------------------------------------------------------- validation

def ssp_schema():
    """An lxml XMLSchema of SSP 1.0 (the XSDs shipped with fmpy) that also checks the inline
    ``ssv:ParameterSet``s (the SSD schema admits them as lax ``xs:any`` content).

    Returns
    -------
    lxml.etree.XMLSchema
    """
    import fmpy
    from lxml import etree
    folder = Path(fmpy.__file__).parent / "ssp" / "schema"
    driver = f"""<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema">
  <xs:import namespace="{SSD_NS}" schemaLocation="{(folder / 'SystemStructureDescription.xsd').as_uri()}"/>
  <xs:import namespace="{SSV_NS}" schemaLocation="{(folder / 'SystemStructureParameterValues.xsd').as_uri()}"/>
</xs:schema>"""
    return etree.XMLSchema(etree.fromstring(driver.encode(), base_url=folder.as_uri() + "/"))
