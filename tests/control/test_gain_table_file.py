"""A gain table written by GainTable.save: atomic, and with the mode the umask gives a new file."""
import os
import stat

import pytest

from gsfmu.control.schedule import GainTable


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_a_saved_table_follows_the_umask(paper_table, tmp_path, umask):
    old = os.umask(umask)
    try:
        path = paper_table.save(tmp_path / "table.json")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    assert not list(tmp_path.glob("*.tmp"))
    assert GainTable.load(path).K.shape == paper_table.K.shape
