"""Figures of a co-simulation run, after the paper's Figures 11-19 (matplotlib, PNG)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gsfmu.model.kinematics import rotation
from gsfmu.model.vehicle import Vehicle
from gsfmu.results.files import decimated, read_results


def equal_scale_3d(ax, x, y, z, pad: float = 0.05) -> None:
    """Limits and box aspect of a 3-D axes so that a metre is as long on every axis (the
    trajectory at true scale); an axis the data hardly spans keeps 5 % of the largest span.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.Axes3D
        The axes.
    x, y, z : array_like
        The plotted data, m.
    pad : float
        Relative margin.
    """
    lo = np.array([np.min(a) for a in (x, y, z)], float)
    hi = np.array([np.max(a) for a in (x, y, z)], float)
    half = np.maximum((hi - lo) / 2, 0.05 * max(float(np.max(hi - lo)), 1e-9)) * (1 + pad)
    mid = (hi + lo) / 2
    ax.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax.set_zlim(mid[2] - half[2], mid[2] + half[2])
    ax.set_box_aspect(tuple(half))


def figures(results_csv, out_dir) -> list[Path]:
    """Write the ten figures of a run (long runs decimated to about 20,000 points a trace,
    :func:`gsfmu.results.files.decimated`); returns their paths.

    Parameters
    ----------
    results_csv : str or path-like
        A results.csv or results.f64.
    out_dir : str or path-like
        Destination folder (created).

    Returns
    -------
    list of Path
        The PNG files.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = decimated(read_results(results_csv))      # <= ~20k points a trace; |p - p_R|'s extremes kept
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = d["time"]
    deg = np.degrees
    written = []

    def save(fig, name):
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    # Fig. 11: horizontal plane (x north up, y east right).
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(d["reference.ref.p.y"], d["reference.ref.p.x"], "k--", label="reference")
    ax.plot(d["plant.p.y"], d["plant.p.x"], "b", label="vehicle")
    ax.set_xlabel("y (east), m")
    ax.set_ylabel("x (north), m")
    ax.set_aspect("equal", "datalim")
    ax.legend()
    ax.set_title("Reference and observed trajectory, horizontal plane")
    save(fig, "fig11_horizontal.png")

    # Fig. 12: 3-D view (altitude = -z up), at true scale.
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(d["reference.ref.p.y"], d["reference.ref.p.x"], -d["reference.ref.p.z"], "k--", label="reference")
    ax.plot(d["plant.p.y"], d["plant.p.x"], -d["plant.p.z"], "b", label="vehicle")
    if len(t):
        equal_scale_3d(ax, np.r_[d["reference.ref.p.y"], d["plant.p.y"]], np.r_[d["reference.ref.p.x"], d["plant.p.x"]],
                       -np.r_[d["reference.ref.p.z"], d["plant.p.z"]])
    ax.set_xlabel("y (east), m")
    ax.set_ylabel("x (north), m")
    ax.set_zlabel("-z (up), m")
    ax.legend()
    ax.set_title("Reference and observed trajectory, 3-D (true scale)")
    save(fig, "fig12_3d.png")

    def panel(name, title, series, unit):
        fig, axes = plt.subplots(len(series), 1, sharex=True, figsize=(7, 1.9 * len(series) + 0.6))
        for ax, (label, y) in zip(np.atleast_1d(axes), series):
            ax.plot(t, y)
            ax.set_ylabel(f"{label}, {unit}" if unit else label)
            ax.grid(True, alpha=0.3)
        np.atleast_1d(axes)[-1].set_xlabel("time, s")
        np.atleast_1d(axes)[0].set_title(title)
        save(fig, name)

    panel("fig13_position_errors.png", "Position errors (vehicle - reference, NED)",
          [("x error", d["error.x"]), ("y error", d["error.y"]), ("z error", d["error.z"]),
           ("|error|", d["error.position"])], "m")
    e_body = body_fixed_errors(d)
    panel("fig13b_position_errors_body.png", "Position errors in body axes (R(lambda)^T (p - p_R))",
          [("along-track", e_body[:, 0]), ("cross-track", e_body[:, 1]), ("vertical", e_body[:, 2])], "m")
    panel("fig14_linear_velocities.png", "Linear velocities (body)",
          [("u", d["plant.nu.u"]), ("v", d["plant.nu.v"]), ("w", d["plant.nu.w"])], "m/s")
    panel("fig15_angular_velocities.png", "Angular velocities (body)",
          [("p", deg(d["plant.nu.p"])), ("q", deg(d["plant.nu.q"])), ("r", deg(d["plant.nu.r"]))], "deg/s")
    panel("fig16_euler_angles.png", "Euler angles",
          [("roll", deg(d["plant.lambda.phi"])), ("pitch", deg(d["plant.lambda.theta"])),
           ("yaw", deg(np.unwrap(d["plant.lambda.psi"])))], "deg")
    panel("fig17_rudder_stern.png", "Rudder and stern planes",
          [("delta_r", deg(d["controller.cmd.delta_r"])), ("delta_s", deg(d["controller.cmd.delta_s"]))], "deg")
    panel("fig18_differential_bow.png", "Differential and bow planes",
          [("delta_d", deg(d["controller.cmd.delta_d"])), ("delta_b", deg(d["controller.cmd.delta_b"]))], "deg")
    fig = _thrust_figure(plt, t, d)
    save(fig, "fig19_thrust.png")
    return written


def _thrust_figure(plt, t, d):
    """Figure 19: the propeller's commanded and actual speed and the thrust at the actual one
    (:meth:`gsfmu.model.vehicle.Vehicle.propeller_thrust` at the surge speed u)."""
    vehicle = Vehicle()
    thrust = [vehicle.propeller_thrust(u, u, n) for u, n in zip(d["plant.nu.u"], d["plant.actual.n"])]
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 4.4))
    axes[0].plot(t, d["controller.cmd.n"], label="command")
    axes[0].plot(t, d["plant.actual.n"], "--", label="actual")
    axes[0].set_ylabel("n, rpm")
    axes[0].legend(loc="lower right")
    axes[0].set_title("Propeller speed and thrust (thrust at u, the nominal vehicle's coefficients)")
    axes[1].plot(t, thrust)
    axes[1].set_ylabel("thrust, N")
    axes[1].set_xlabel("time, s")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig


def body_fixed_errors(d) -> np.ndarray:
    """The position error R(lambda)^T (p - p_R) in the vehicle's body axes at every sample:
    along-track, cross-track, vertical (m).

    Parameters
    ----------
    d : mapping
        Result columns (``plant.p.*``, ``reference.ref.p.*``, ``plant.lambda.*``).

    Returns
    -------
    (n, 3) array
    """
    e = np.column_stack([d[f"plant.p.{a}"] - d[f"reference.ref.p.{a}"] for a in "xyz"])
    lam = zip(d["plant.lambda.phi"], d["plant.lambda.theta"], d["plant.lambda.psi"])
    return np.array([rotation(angles).T @ ek for angles, ek in zip(lam, e)]).reshape(-1, 3)


def design_figures(table, out_dir, vehicle=None, omega=None) -> list[Path]:
    """The paper's Figure 10 per design point: |T(j omega)| from the commands zeta [x, y, z, phi]
    to [p_E, phi_E], for the implemented law (solid) and the operator the LMIs shape (dashed);
    grey: the largest cross-channel magnitude of the implemented loop.  One PNG per point.

    Parameters
    ----------
    table : GainTable
        The designed table.
    out_dir : str or path-like
        Destination folder (created).
    vehicle : Vehicle, optional
        The plant (default: the nominal NPS AUV).
    omega : (n,) array, optional
        Frequencies, rad/s.

    Returns
    -------
    list of Path
        The PNG files.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gsfmu.control.analysis import CHANNELS, frequency_response
    from gsfmu.model.linearize import error_linearization
    from gsfmu.model.trim import Eta, trim_eta
    omega = np.logspace(-2, 2, 400) if omega is None else np.asarray(omega, float)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for rec in table.points:
        V, yr, g = rec["eta"]
        lin = error_linearization(trim_eta(Eta(V, yr, g), vehicle), vehicle, coords="eq59")
        K = table.K[tuple(rec["index"])]
        H = {op: np.abs(frequency_response(lin, K, omega, op)) for op in ("implemented", "lmi")}
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for c, name in enumerate(CHANNELS):
            line, = ax.semilogx(omega, 20 * np.log10(H["implemented"][:, c, c]), label=f"{name} -> {name}")
            ax.semilogx(omega, 20 * np.log10(H["lmi"][:, c, c]), "--", color=line.get_color())
        off = H["implemented"].copy()
        off[:, range(4), range(4)] = 0.0
        ax.semilogx(omega, 20 * np.log10(np.maximum(off.max(axis=(1, 2)), 1e-12)), color="0.6", lw=1,
                    label="largest cross channel")
        ax.axhline(-3.0, color="k", lw=0.5, ls=":")
        ax.set_ylim(-60, 10)
        ax.set_xlabel("omega (rad/s)")
        ax.set_ylabel("|T| (dB)")
        ax.set_title(f"Command responses, V = {V:g} m/s, yaw rate = {math.degrees(yr):.1f} deg/s, "
                     f"gamma = {math.degrees(g):.1f} deg\n(solid: implemented law; dashed: LMI operator)",
                     fontsize=9)
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8, loc="lower left")
        fig.tight_layout()
        path = out / f"fig10_V{V:g}_yr{math.degrees(yr):+.1f}_g{math.degrees(g):+.1f}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
