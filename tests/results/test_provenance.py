"""summary.json's ``provenance`` (gsfmu.results.provenance), without FMUs: the scenario file's
hash is that of the bytes loaded, the gain table is the file the controller's parameter names or
the one embedded in its FMU, hashed as stored, and each FMU is named by its modelDescription's
GUID.  (tests/cli/test_cli_run.py checks the block of real runs and the report's header.)"""
import hashlib
import zipfile
from pathlib import Path
from types import SimpleNamespace

from gsfmu import __version__
from gsfmu.results import provenance
from gsfmu.scenario.scenario import load_scenario, parse_scenario

S_MANOEUVRE = Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre.toml"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def test_the_scenario_file_is_hashed_as_its_bytes_were_read(tmp_path):
    """CRLF line ends and a non-ASCII description: the hash is of the file's bytes as they
    are, not of the text after decoding; a scenario parsed from text has none and still
    equals the loaded one."""
    text = S_MANOEUVRE.read_text().replace('description = """', 'description = """Manœuvre en S: ', 1)
    path = tmp_path / "crlf.toml"
    path.write_bytes(text.replace("\n", "\r\n").encode("utf-8"))
    loaded = load_scenario(path)
    assert loaded.source_sha256 == _sha(path.read_bytes()) != _sha(text.encode("utf-8"))
    assert provenance.scenario_file(loaded) == {"path": str(path.resolve()), "sha256": _sha(path.read_bytes())}
    parsed = parse_scenario(path.read_text(), str(path))
    assert parsed.source_sha256 is None and parsed == loaded
    assert provenance.scenario_file(parse_scenario(text)) == {"path": None, "sha256": None}


def _controller_fmu(path: Path, table: bytes | None) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
        if table is not None:
            z.writestr("resources/gain_table.json", table)
    return path


def test_the_gain_table_is_the_named_file_or_the_one_the_controller_fmu_carries(tmp_path):
    embedded = b'{"format": "embedded"}\n'
    fmu = _controller_fmu(tmp_path / "GainScheduledController.fmu", embedded)
    named = tmp_path / "table.json"
    named.write_bytes(b'{"format": "file"}\n')
    assert provenance.gain_table("", fmu) == {
        "embedded": True, "path": str(fmu.resolve()), "member": "resources/gain_table.json",
        "sha256": _sha(embedded)}
    assert provenance.gain_table(str(named), fmu) == {
        "embedded": False, "path": str(named.resolve()), "member": None, "sha256": _sha(named.read_bytes())}
    assert provenance.gain_table(str(tmp_path / "gone.json"), fmu)["sha256"] is None
    bare = _controller_fmu(tmp_path / "bare.fmu", None)
    assert provenance.gain_table("", bare)["sha256"] is None


def test_the_block_names_the_version_and_each_fmu_by_its_guid(tmp_path):
    fmu = _controller_fmu(tmp_path / "GainScheduledController.fmu", b"{}")
    made = provenance.inputs(load_scenario(S_MANOEUVRE), fmu, "")
    assert made["gsfmu_version"] == __version__
    assert made["scenario"]["sha256"] == _sha(S_MANOEUVRE.read_bytes())
    assert made["gain_table"]["embedded"] and made["gain_table"]["sha256"] == _sha(b"{}")
    slaves = [SimpleNamespace(name="plant", path="fmus/AuvPlant.fmu",
                              md=SimpleNamespace(modelName="AuvPlant", guid="{1234}"))]
    assert provenance.fmus(slaves) == {"plant": {"path": str(Path("fmus/AuvPlant.fmu").resolve()),
                                                 "model": "AuvPlant", "guid": "{1234}"}}
