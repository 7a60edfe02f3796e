"""Gain table over a rectangular eta grid, and its multilinear interpolation (paper section 7.2).

A :class:`GainTable` holds K (5 x 17, physical units, state order of
:mod:`gsfmu.control.synthesis`) at every node of the grid V x yaw rate x gamma, plus the design
metadata; it is stored as one versioned JSON file.  :class:`GainSchedule` interpolates
K entry-wise, multilinearly (not on a Delaunay triangulation, which is not multilinear),
clamped to the grid box (never extrapolated); queries outside the box are counted.

Format versions: 2 adds per point ``h_max`` (the largest communication step per coupling,
:mod:`gsfmu.control.analysis`) and ``command_response``; version 1 tables still load, and only
:meth:`GainTable.h_max_grid` / :meth:`GainSchedule.h_max_at` refuse them (redesign).

Scheduling variable (:func:`eta_from_state`): V = |v|, yaw rate = psi_dot from
lambda_dot = Q(lambda) omega, gamma = asin(-z_dot / |p_dot|) from the inertial velocity
p_dot = R(lambda) v (z is down, so climbing gives gamma > 0 as in Table I).
"""
from __future__ import annotations

import bisect
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "gsfmu-gain-table"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)


@dataclass
class GainTable:
    """K(eta) on the grid ``speeds x yaw_rates x gammas`` (SI: m/s, rad/s, rad).

    Attributes
    ----------
    speeds : (nV,) array
        Grid speeds V, m/s, increasing.
    yaw_rates : (nY,) array
        Grid yaw rates, rad/s, increasing.
    gammas : (nG,) array
        Grid flight-path angles, rad, increasing.
    K : (nV, nY, nG, 5, 17) array
        Gains, inputs [rad x 4, rpm] per state [dv (m/s), domega (rad/s), p_E (m),
        lambda_E (rad), x_I (m s x 3, rad s x 2)].
    points : list of dict
        Per-node design record.
    spec : dict
        The design specification.
    meta : dict
        Provenance (versions, times).
    actuators : dict or None
        The plant it was designed for: None (no actuator dynamics, the paper's plant) or the
        :class:`gsfmu.model.actuators.ActuatorParams` as a dict; then K is (..., 5, 22), the last
        five columns Ka on the actual actuator positions (rad x 4, rpm).
    """
    speeds: np.ndarray
    yaw_rates: np.ndarray
    gammas: np.ndarray
    K: np.ndarray                     # (nV, nY, nG, 5, 17)
    points: list[dict] = field(default_factory=list)   # per-node design record
    spec: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    actuators: dict | None = None     # the plant designed for: None, or ActuatorParams.to_dict()
    feedback = "state"                # the kind of controller (gsfmu.control.dynamic_controller: "output")

    def __post_init__(self):
        self.speeds = np.asarray(self.speeds, float)
        self.yaw_rates = np.asarray(self.yaw_rates, float)
        self.gammas = np.asarray(self.gammas, float)
        self.K = np.asarray(self.K, float)
        if self.actuators is not None:
            from gsfmu.model.actuators import ActuatorParams
            self.actuators = ActuatorParams.from_dict(self.actuators).to_dict()     # validated
        shape = (len(self.speeds), len(self.yaw_rates), len(self.gammas), 5, 17 if self.actuators is None else 22)
        if self.K.shape != shape:
            raise ValueError(f"gain table K has shape {self.K.shape}, expected {shape}")
        check_grid(self, "gain table")

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.speeds, self.yaw_rates, self.gammas

    def bounds(self) -> tuple[tuple[float, float], ...]:
        return tuple((float(a[0]), float(a[-1])) for a in self.axes)

    def h_max_grid(self, coupling: str = "extrapolated") -> np.ndarray:
        """h_max (s) of every node for one coupling ("held" or "extrapolated"), shape (nV, nY, nG)."""
        out = np.full(self.K.shape[:3], np.nan)
        for rec in self.points:
            if coupling not in rec.get("h_max", {}):
                raise ValueError(f"gain table has no h_max for coupling {coupling!r} at eta = {rec.get('eta')} "
                                 "(made before gain-table version 2): re-run gsfmu design")
            out[tuple(rec["index"])] = rec["h_max"][coupling]
        if np.isnan(out).any():
            raise ValueError("gain table lacks the design record of some grid nodes: no h_max there")
        return out

    def to_dict(self) -> dict:
        return {
            "format": FORMAT, "version": FORMAT_VERSION,
            "units": {"speeds": "m/s", "yaw_rates": "rad/s", "gammas": "rad",
                      "K": "du [rad, rad, rad, rad, rpm] per [dv (m/s), domega (rad/s), p_E (m), "
                           "lambda_E (rad), x_I (m s, m s, m s, rad s, rad s)]"},
            "grid": {"speeds": self.speeds.tolist(), "yaw_rates": self.yaw_rates.tolist(),
                     "gammas": self.gammas.tolist()},
            "K": self.K.tolist(), "points": self.points, "spec": self.spec, "meta": self.meta,
            "plant": {"actuators": self.actuators},
        }

    def save(self, path) -> Path:
        """Write atomically (a temporary file renamed into place): never half a table.  The
        file gets the mode a plain ``open`` would give it (0666 less the umask), not the
        0600 of the temporary file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        umask = os.umask(0)
        os.umask(umask)
        try:
            os.fchmod(fd, 0o666 & ~umask)
            with os.fdopen(fd, "w") as fh:
                json.dump(self.to_dict(), fh, indent=1)
                fh.write("\n")
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
        return path

    @classmethod
    def from_dict(cls, d: dict) -> "GainTable":
        if d.get("format") != FORMAT:
            raise ValueError(f"not a gsfmu gain table (format={d.get('format')!r})")
        if d.get("kind", "state_feedback") != "state_feedback":
            raise ValueError(f"the gain table holds an {d['kind']} controller, not a state-feedback gain "
                             "(gsfmu.control.dynamic_controller.ControllerTable reads it)")
        if d.get("version") not in READABLE_VERSIONS:
            raise ValueError(f"gain table version {d.get('version')!r} is not supported "
                             f"(this gsfmu reads {', '.join(map(str, READABLE_VERSIONS))})")
        g = d["grid"]
        return cls(g["speeds"], g["yaw_rates"], g["gammas"], np.array(d["K"]),
                   d.get("points", []), d.get("spec", {}), d.get("meta", {}),
                   (d.get("plant") or {}).get("actuators"))      # tables without "plant": no actuators

    @classmethod
    def load(cls, path) -> "GainTable":
        return cls.from_dict(read_table_file(path))


def check_grid(table, what: str) -> None:
    """Raise ValueError unless the table's three axes are finite and strictly increasing and
    its ``K`` is finite (``what`` names the table in the message).

    Parameters
    ----------
    table : GainTable or ControllerTable
        With ``speeds``, ``yaw_rates``, ``gammas`` and ``K`` as arrays.
    what : str
        The kind of table, for the message.
    """
    for name in ("speeds", "yaw_rates", "gammas"):
        ax = getattr(table, name)
        if ax.ndim != 1 or len(ax) == 0 or np.any(np.diff(ax) <= 0) or not np.all(np.isfinite(ax)):
            raise ValueError(f"{what} axis {name} must be finite and strictly increasing, got {ax}")
    if not np.all(np.isfinite(table.K)):
        raise ValueError(f"{what} K contains non-finite values")


def read_table_file(path) -> dict:
    """The JSON of a gain-table file; ValueError naming the file when it cannot be read.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read gain table {path}: {exc}") from None


class GainSchedule:
    """Multilinear interpolation of K over the table's grid, clamped at the boundary.

    ``gains(eta)`` returns K (5 x 17); ``clamped`` tells whether the last query was outside
    the grid box, and ``clamp_count`` how many queries were.

    Parameters
    ----------
    table : GainTable
        The gains to interpolate.
    """

    def __init__(self, table: GainTable):
        self.table = table
        self._axes = [[float(v) for v in a] for a in table.axes]      # plain floats: bisect, no numpy per call
        self._K = table.K
        self.clamp_count = 0
        self.clamped = False
        self._h_max = {}

    def _locate(self, axis: list, q: float) -> tuple[int, float, bool]:
        n = len(axis)
        if n == 1:
            return 0, 0.0, q != axis[0]
        out = q < axis[0] or q > axis[-1]
        q = min(max(q, axis[0]), axis[-1])
        j = min(bisect.bisect_right(axis, q) - 1, n - 2)
        return j, (q - axis[j]) / (axis[j + 1] - axis[j]), out

    def h_max_at(self, eta, coupling: str = "extrapolated") -> float:
        """Largest safe communication step (s) at eta: the minimum of the stored h_max over
        the grid nodes that carry interpolation weight at eta (the node itself on a node,
        the cell's corners inside; clamped like :meth:`gains`, not counted as a query).
        Conservative: h_max between nodes is not interpolated upwards."""
        if coupling not in self._h_max:
            self._h_max[coupling] = self.table.h_max_grid(coupling)
        grid = self._h_max[coupling]
        corners = []
        for a, q in zip(self._axes, eta):
            j, w, _ = self._locate(a, float(q))
            corners.append([j + d for d, f in ((0, 1 - w), (1, w)) if f != 0.0])
        return float(min(grid[i, j, k] for i in corners[0] for j in corners[1] for k in corners[2]))

    def h_max_min(self, coupling: str = "extrapolated") -> float:
        """The smallest stored h_max (s) of the whole table for one coupling: the limit
        before the scheduling point is known."""
        if coupling not in self._h_max:
            self._h_max[coupling] = self.table.h_max_grid(coupling)
        return float(self._h_max[coupling].min())

    def gains(self, eta) -> np.ndarray:
        """K at eta = (V, yaw rate, gamma) in SI units."""
        loc = [self._locate(a, float(q)) for a, q in zip(self._axes, eta)]
        # A one-point axis (e.g. a single speed) holds its only value without counting as out.
        self.clamped = any(out for (a, (_, _, out)) in zip(self._axes, loc) if len(a) > 1)
        self.clamp_count += self.clamped
        K = np.zeros(self._K.shape[3:])
        (i, wi, _), (j, wj, _), (k, wk, _) = loc
        for di, fi in ((0, 1 - wi), (1, wi)):
            if fi == 0.0:
                continue
            for dj, fj in ((0, 1 - wj), (1, wj)):
                if fj == 0.0:
                    continue
                for dk, fk in ((0, 1 - wk), (1, wk)):
                    if fk == 0.0:
                        continue
                    K += (fi * fj * fk) * self._K[i + di, j + dj, k + dk]
        return K


def eta_from_state(nu, lam) -> tuple[float, float, float]:
    """Scheduling variable from measurements: (|v|, psi_dot, gamma), SI units.

    Parameters
    ----------
    nu : sequence of 6 float
        [u, v, w] (m/s), [p, q, r] (rad/s).
    lam : sequence of 3 float
        [phi, theta, psi], rad (psi unused).

    Returns
    -------
    V : float
        Speed, m/s.
    psi_dot : float
        Yaw rate, rad/s.
    gamma : float
        Flight-path angle, rad, > 0 climbing.
    """
    u, v, w, p, q, r = (float(a) for a in nu)
    phi, theta = float(lam[0]), float(lam[1])
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    V = math.sqrt(u * u + v * v + w * w)
    psi_dot = (q * sf + r * cf) / ct
    climb = u * st - v * sf * ct - w * cf * ct           # -z_dot (z is down)
    gamma = math.asin(max(-1.0, min(1.0, climb / V))) if V > 0 else 0.0
    return V, psi_dot, gamma


def plant_mismatch(designed, plant) -> str | None:
    """Why a gain table designed for the actuators ``designed`` may not control a plant with
    ``plant``, or None when they agree (to 1e-9 relative).

    Parameters
    ----------
    designed : dict or None
        The table's :attr:`GainTable.actuators`.
    plant : ActuatorParams or None
        The connected plant's actuator dynamics.

    Returns
    -------
    str or None
    """
    have = None if plant is None else plant.to_dict()
    if designed is None and have is None:
        return None
    if designed is not None and have is not None and set(designed) == set(have) and all(
            math.isclose(designed[k], have[k], rel_tol=1e-9, abs_tol=1e-12) for k in have):
        return None
    def text(d):
        return "no actuator dynamics" if d is None else f"actuators {d}"
    return (f"the gain table was designed for a plant with {text(designed)}, but the plant has {text(have)}; "
            "design a table for this plant (gsfmu design --actuators) or set the plant to match")
