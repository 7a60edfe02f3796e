"""The outcome of the shipped campaign (scenarios/currents.toml) as the documentation states
it: docs/campaigns.md's table (written by ``make campaign-bench``) and README.md's count, for
tests that run the campaign and check that the documents still say what it does."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ROW = re.compile(r"^\| (\d+) \| (ok|failed) \| ([^|]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ", re.M)


def documented_outcome() -> dict:
    """{"ok", "failed"} from docs/campaigns.md's sentence and README's, which must agree, and
    "rows": {direction_deg: {"status", "cause", "max_position_error_m", "end_error_max_m"}}
    from the docs' table; "readme_ok_direction": the one direction README says passes."""
    docs = (ROOT / "docs" / "campaigns.md").read_text()
    section = docs[docs.index("## The shipped campaign: scenarios/currents.toml"):docs.index("## Campaign files")]
    ok, failed = map(int, re.search(r"\*\*(\d+) ok, (\d+) failed\*\*", section).groups())
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"\*\*(\d+) ok and (\d+) failed\*\*\s+of its (\d+) runs, status (\d)", readme)
    assert m and (int(m[1]), int(m[2])) == (ok, failed), "README.md and docs/campaigns.md disagree"
    ok_direction = re.search(r"in every direction\s+but (\d+) deg", readme)
    rows = {float(r[0]): {"status": r[1], "cause": "" if r[2].strip() == "-" else r[2].strip(), "max_position_error_m": float(r[3]),
                          "end_error_max_m": float(r[5])} for r in ROW.findall(section)}
    return {"ok": ok, "failed": failed, "runs": int(m[3]), "status": int(m[4]), "rows": rows,
            "readme_ok_direction": float(ok_direction[1]) if ok_direction else None}
