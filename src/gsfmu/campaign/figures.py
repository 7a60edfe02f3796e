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


def _error_vs_current(path: Path, campaign: Campaign, ok: list[dict], bad: set, plt) -> Path:
    """Max and largest end-of-segment error against the current's direction and speed."""
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2))
    cur = [_current(campaign, r) for r in ok]
    err = [r["max_position_error_m"] for r in ok]
    end = [r["end_error_max_m"] if r["end_error_max_m"] is not None else np.nan for r in ok]
    sc = ax[0].scatter([c[1] % 360 for c in cur], err, c=[c[0] for c in cur], cmap="viridis", label="max")
    ax[0].scatter([c[1] % 360 for c in cur], end, marker="x", color="C3", label="largest end-of-segment")
    fig.colorbar(sc, ax=ax[0], label="current speed (m/s)")
    ax[0].set_xlabel("current direction (deg, NED, flowing to)")
    ax[0].set_ylabel("|p - p_R| (m)")
    ax[0].set_xticks(range(0, 361, 45))
    ax[0].legend()
    sc = ax[1].scatter([c[0] for c in cur], err, c=[c[1] % 360 for c in cur], cmap="twilight", label="max")
    ax[1].scatter([c[0] for c in cur], end, marker="x", color="C3", label="largest end-of-segment")
    fig.colorbar(sc, ax=ax[1], label="current direction (deg)")
    ax[1].set_xlabel("current speed (m/s)")
    ax[1].legend()
    for r, c in zip(ok, cur):
        if r["index"] in bad:
            for a, x in ((ax[0], c[1] % 360), (ax[1], c[0])):
                a.scatter([x], [r["max_position_error_m"]], s=160, facecolors="none", edgecolors="red")
                a.annotate(r.get("cause") or "failed", (x, r["max_position_error_m"]), color="red", fontsize=7,
                           xytext=(6, 4), textcoords="offset points")
    fig.suptitle(f"{campaign.name}: tracking error against the ocean current")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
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
