"""The README's quoted figures, read from its text, for the tests that hold them to fresh runs."""
import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def quoted(pattern: str) -> list[tuple[float, int]]:
    """(number, decimals) of each group of the README sentence matching ``pattern`` (the text
    with its line breaks and runs of spaces made single spaces)."""
    m = re.search(pattern, " ".join(README.read_text().split()))
    assert m is not None, f"README no longer says {pattern!r}: update the test with it"
    return [(float(g), len(g.partition(".")[2])) for g in m.groups()]


def agrees(figure: tuple[float, int], value: float) -> bool:
    """``value`` rounds to the quoted figure: within half a unit of its last decimal."""
    number, decimals = figure
    return abs(value - number) <= 0.5 * 10.0 ** -decimals + 1e-9
