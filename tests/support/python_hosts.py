"""Python hosts of other CPython versions: virtual environments with fmpy (and, on request,
more) and nothing of gsfmu, kept in ``.venv-hosts/`` of the checkout between test runs."""
from __future__ import annotations

import fcntl
import glob
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HOSTS = ROOT / ".venv-hosts"


def interpreter(minor: int) -> Path:
    """A CPython 3.<minor> interpreter of this machine (pyenv's first, then PATH)."""
    found = sorted(glob.glob(str(Path.home() / f".pyenv/versions/3.{minor}.*/bin/python3.{minor}")))
    path = found[-1] if found else shutil.which(f"python3.{minor}")
    if not path:
        raise FileNotFoundError(f"no CPython 3.{minor} on this machine (looked in ~/.pyenv/versions and PATH); "
                                "the FMUs are tested in Python hosts 3.10, 3.12 and 3.13")
    return Path(path)


def host_python(minor: int, packages=("fmpy",)) -> Path:
    """The python of a venv of CPython 3.<minor> with ``packages`` installed (created once);
    no packages: a venv with nothing but pip (no numpy)."""
    venv = HOSTS / f"3.{minor}-{'-'.join(packages) or 'bare'}"
    python = venv / "bin" / "python"
    marker = venv / ".installed"
    HOSTS.mkdir(exist_ok=True)
    with open(HOSTS / f"{venv.name}.lock", "w") as lock:   # test processes running side by side make it once
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not marker.exists():
            shutil.rmtree(venv, ignore_errors=True)
            subprocess.run([str(interpreter(minor)), "-m", "venv", str(venv)], check=True)
            if packages:
                subprocess.run([str(python), "-m", "pip", "install", "--quiet", *packages], check=True)
            marker.write_text(" ".join(packages) + "\n")
    return python
