"""The external programs an FMU build runs (binutils, patchelf, gcc), found one way."""
from __future__ import annotations

import shutil
import sys
from pathlib import Path


def build_tool(name: str, error: type[Exception], purpose: str) -> str:
    """The path of a build tool: from this interpreter's bin folder (patchelf's wheel puts
    it there), else from PATH.

    Parameters
    ----------
    name : str
        The program, e.g. "readelf", "patchelf", "gcc".
    error : type of Exception
        Raised when it is not found (the calling step's own error).
    purpose : str
        What it is needed for, completing "it is needed to ...".

    Returns
    -------
    str
        The program's path.

    Raises
    ------
    error
        The program is neither beside the interpreter nor on PATH.
    """
    beside = Path(sys.executable).parent / name
    path = str(beside) if beside.is_file() else shutil.which(name)
    if path is None:
        raise error(f"{name!r} not found on PATH; it is needed to {purpose}")
    return path
