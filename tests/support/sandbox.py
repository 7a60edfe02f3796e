"""Run a command where the build machine's Python cannot be reached: a mount namespace with
an empty tmpfs over the build user's home, the checkout, the venv, /tmp and every Python
installation, /dev/null over every libpython and python executable elsewhere, as an
unprivileged user, with an empty environment.

What the command needs (an unpacked FMU, a host binary) must be in :func:`workdir`, a
world-readable folder under /var/tmp that stays visible.
"""
from __future__ import annotations

import glob
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOBODY = 65534


def workdir() -> Path:
    """A fresh world-readable folder outside everything the sandbox hides."""
    d = Path(tempfile.mkdtemp(prefix="gsfmu-sandbox-", dir="/var/tmp"))
    d.chmod(0o755)
    return d


def hidden_dirs() -> list[str]:
    """Folders replaced by an empty tmpfs."""
    dirs = {str(Path.home()), str(ROOT), sys.prefix, sys.base_prefix, "/tmp", "/opt",
            *glob.glob("/usr/lib/python3*"), *glob.glob("/usr/local/lib/python3*"),
            *glob.glob("/usr/lib/google-cloud-sdk")}
    # any other folder that holds a Python installation (a libpython outside the system's lib dirs)
    system = ("/usr/lib/x86_64-linux-gnu", "/lib/x86_64-linux-gnu", "/usr/local/lib")
    found = subprocess.run(["find", "/usr", "-name", "libpython3*.so*", "-not", "-type", "d"],
                           capture_output=True, text=True, check=False).stdout.split()
    for lib in found:
        if not lib.startswith(system) and not any(lib.startswith(d + "/") for d in dirs):
            dirs.add(str(Path(lib).parent))
    dirs = {d for d in dirs if os.path.isdir(d) and not d.startswith("/var/tmp")}
    # a folder inside another hidden one is hidden with it (and could not be mounted on)
    return sorted(d for d in dirs if not any(d.startswith(o.rstrip("/") + "/") for o in dirs if o != d))


def hidden_files() -> list[str]:
    """Files (not symlinks) replaced by /dev/null: libpython and python binaries elsewhere."""
    pats = ["/usr/lib/x86_64-linux-gnu/libpython3*", "/lib/x86_64-linux-gnu/libpython3*",
            "/usr/local/lib/libpython3*", "/usr/bin/python3*", "/usr/local/bin/python3*"]
    return sorted(f for p in pats for f in glob.glob(p) if os.path.isfile(f) and not os.path.islink(f))


def run(cmd: list[str], timeout: float = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``cmd`` in the sandbox; the script first checks that the build machine's Python is
    really gone (exit code 90 if not)."""
    mounts = [f"mount -t tmpfs none {shlex.quote(d)}" for d in hidden_dirs()]
    mounts += [f"mount --bind /dev/null {shlex.quote(f)}" for f in hidden_files()]
    probes = [sys.executable, str(Path(sys.base_prefix) / "lib"), str(ROOT / "src")]
    checks = [f"if [ -e {shlex.quote(p)} ]; then echo 'sandbox: {p} still visible' >&2; exit 90; fi"
              for p in probes]
    envs = " ".join(shlex.quote(f"{k}={v}") for k, v in {"PATH": "/usr/bin:/bin", **(env or {})}.items())
    if os.geteuid() == 0:
        drop = f"setpriv --reuid={NOBODY} --regid={NOBODY} --clear-groups"
        unshare = ["unshare", "-m"]
    else:                  # already unprivileged: a user namespace gives the mount rights
        drop = ""
        unshare = ["unshare", "-r", "-m"]
    script = "\n".join(["set -e", *mounts, *checks, "cd /",
                        f"exec {drop} env -i {envs} {' '.join(shlex.quote(c) for c in cmd)}"])
    return subprocess.run([*unshare, "sh", "-c", script], capture_output=True, text=True, timeout=timeout,
                          check=False)
