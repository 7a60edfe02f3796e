"""The campaign figures (PNG): what was varied against the figures of merit, failures by cause, the worst runs."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gsfmu.campaign.spec import Campaign


def _current(campaign: Campaign, r: dict) -> tuple[float, float]:
    c = campaign.scenario.current
    speed = r.get("current.speed_m_s", c.speed)
    direction = r.get("current.direction_deg", math.degrees(c.direction))
    return speed, direction


def _count(n: int, noun: str) -> str:
    """``n`` and ``noun``, plural when ``n`` != 1: "1 speed", "3 speeds"."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def error_vs_current_figure(campaign: Campaign, ok: list[dict], bad: set, plt):
    """The figure of error_vs_current.png: the max and the largest end-of-segment |p - p_R|
    against the current's direction (when more than one is run, or only one speed) and
    against its speed (when more than one), each coloured by the other when it varies;
    failed runs ringed and labelled with their cause; one legend below the panels.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    ok : list of dict
        The rows with a finite max error.
    bad : set
        Indices of the failed runs.
    plt : module
        matplotlib.pyplot.

    Returns
    -------
    matplotlib.figure.Figure
    """
    cur = [_current(campaign, r) for r in ok]
    speeds = sorted({c[0] for c in cur})
    directions = sorted({c[1] % 360 for c in cur})
    axes_of = (["direction"] if len(directions) > 1 or len(speeds) <= 1 else []) + (["speed"] if len(speeds) > 1 else [])
    fig, axs = plt.subplots(1, len(axes_of), figsize=(6.2 * len(axes_of) + 0.6, 4.6), layout="constrained",
                            squeeze=False)
    err = [r["max_position_error_m"] for r in ok]
    end = [r["end_error_max_m"] if r["end_error_max_m"] is not None else np.nan for r in ok]
    for ax, kind in zip(axs[0], axes_of):
        x = [c[1] % 360 if kind == "direction" else c[0] for c in cur]
        other = [c[0] for c in cur] if kind == "direction" else [c[1] % 360 for c in cur]
        varied = len(speeds if kind == "direction" else directions) > 1
        colour = dict(c=other, cmap="viridis" if kind == "direction" else "twilight") if varied else dict(color="C0")
        sc = ax.scatter(x, err, label="max |p - p_R|", zorder=3, **colour)
        ax.scatter(x, end, marker="x", color="C3", label="largest end-of-segment |p - p_R|", zorder=3)
        if varied:
            fig.colorbar(sc, ax=ax, label="current speed (m/s)" if kind == "direction" else "current direction (deg)")
        mid = (min(x) + max(x)) / 2
        for r, xi in zip(ok, x):
            if r["index"] in bad:
                y = r["max_position_error_m"]
                ax.scatter([xi], [y], s=160, facecolors="none", edgecolors="red", zorder=4,
                           label="failed run (its cause)")
                right = xi <= mid
                ax.annotate(r.get("cause") or "failed", (xi, y), color="red", fontsize=7,
                            xytext=(7 if right else -7, 5), textcoords="offset points",
                            ha="left" if right else "right")
        ax.set_ylabel("|p - p_R| (m)")
        if kind == "direction":
            ax.set_xlabel("current direction (deg, NED, flowing to)")
            ax.set_xticks(range(0, 360, 45))
            ax.set_xlim(-22.5, 360.0)
            at = f"at {speeds[0]:g} m/s" if len(speeds) == 1 else f"{_count(len(speeds), 'speed')} (colour)"
            ax.set_title(f"against the direction: {_count(len(directions), 'direction')}, {at}", fontsize=10)
        else:
            ax.set_xlabel("current speed (m/s)")
            at = f"to {directions[0]:g} deg" if len(directions) == 1 else \
                f"{_count(len(directions), 'direction')} (colour)"
            ax.set_title(f"against the speed: {_count(len(speeds), 'speed')}, {at}", fontsize=10)
    handles, labels = axs[0][0].get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    fig.legend(unique.values(), unique.keys(), loc="outside lower center", ncol=len(unique), fontsize=9)
    fig.suptitle(f"{campaign.name}: tracking error against the ocean current ({_count(len(ok), 'run')})")
    return fig


def _error_vs_current(path: Path, campaign: Campaign, ok: list[dict], bad: set, plt) -> Path:
    """error_vs_current.png (:func:`error_vs_current_figure`), every label inside it."""
    fig = error_vs_current_figure(campaign, ok, bad, plt)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def figures(out_dir: Path, campaign: Campaign, rows: list[dict], n_worst: int = 3) -> list[Path]:
    """error_distributions.png, worst_trajectories.png and, for a campaign that varies the
    current, error_vs_current.png (failed runs ringed and labelled with their cause).

    Parameters
    ----------
    out_dir : str or path-like
        Destination folder (created).
    campaign : Campaign
        The campaign.
    rows : list of dict
        The runs' rows.
    n_worst : int
        Trajectories shown.

    Returns
    -------
    list of Path
        The PNG files written.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    ok = [r for r in rows if r["max_position_error_m"] is not None and math.isfinite(r["max_position_error_m"])]
    bad = {r["index"] for r in rows if r["status"] != "ok"}
    n_seg = len(campaign.scenario.segments)

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    bins = max(5, min(40, len(ok) // 2 or 1))
    ax[0].hist([r["max_position_error_m"] for r in ok], bins=bins, color="C0")
    ax[0].set_xlabel("max |p - p_R| (m)")
    ax[0].set_ylabel("runs")
    ends = [r["end_error_max_m"] for r in ok if r["end_error_max_m"] is not None]
    ax[1].hist(ends, bins=bins, color="C1")
    ax[1].set_xlabel("largest end-of-segment |p - p_R| (m)")
    from matplotlib.ticker import MaxNLocator
    for a in ax[:2]:
        a.yaxis.set_major_locator(MaxNLocator(integer=True))
    data = [[r[f"end_error_seg{k}_m"] * 100 for r in ok if r[f"end_error_seg{k}_m"] is not None]
            for k in range(n_seg)]
    ax[2].boxplot([d if d else [np.nan] for d in data])
    ax[2].set_xticks(range(1, n_seg + 1), [str(k) for k in range(n_seg)])
    ax[2].set_xlabel("segment")
    ax[2].set_ylabel("end-of-segment |p - p_R| (cm)")
    fig.suptitle(f"{campaign.name}: error distributions over {len(ok)} runs ({len(bad)} failed)")
    fig.tight_layout()
    written.append(out_dir / "error_distributions.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    if any(q.startswith("current.") for q in campaign.varied):
        written.append(_error_vs_current(out_dir / "error_vs_current.png", campaign, ok, bad, plt))

    worst = sorted((r for r in rows if r.get("trajectory")), key=lambda r: -(r["max_position_error_m"] or 0))
    worst = worst[:n_worst]
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    for k, r in enumerate(worst):
        tr = r["trajectory"]
        label = f"run {r['index']}: max {r['max_position_error_m']:.2f} m" + (
            f" (failed: {r.get('cause') or '?'})" if r["index"] in bad else "")
        if k == 0:
            ax[0].plot(tr["ref.y"], tr["ref.x"], "k--", lw=1, label="reference")
        ax[0].plot(tr["p.y"], tr["p.x"], color=f"C{k}", label=label)
        e = np.linalg.norm(np.array([tr["p.x"], tr["p.y"], tr["p.z"]]) - np.array([tr["ref.x"], tr["ref.y"], tr["ref.z"]]),
                           axis=0)
        ax[1].plot(tr["t"], e, color=f"C{k}", label=label)
    ax[0].set_xlabel("east (m)")
    ax[0].set_ylabel("north (m)")
    ax[0].axis("equal")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("|p - p_R| (m)")
    ax[1].legend(fontsize=8)
    fig.suptitle(f"{campaign.name}: the {len(worst)} worst runs")
    fig.tight_layout()
    written.append(out_dir / "worst_trajectories.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    return written
