"""What each run of a campaign is: the sampled inputs and the FMU parameter overrides they map to."""
from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np

from gsfmu.campaign.spec import Campaign, CampaignError


def sample_inputs(campaign: Campaign) -> list[dict]:
    """The varied inputs of every run, in run order: the grid product (last key fastest)
    times ``samples`` draws of numpy ``default_rng(seed)``, quantity by quantity in file
    order.  Same file, same list.

    Parameters
    ----------
    campaign : Campaign
        The campaign.

    Returns
    -------
    list of dict
        {quantity: value} per run, in the quantities' units.
    """
    points = [dict(zip(campaign.grid, combo)) for combo in itertools.product(*campaign.grid.values())]
    reps = max(1, campaign.samples)
    runs = [dict(p) for p in points for _ in range(reps)]
    rng = np.random.default_rng(campaign.seed)
    for q, dist in campaign.random.items():
        for run, x in zip(runs, dist.draw(rng, len(runs))):
            run[q] = float(x)
    return runs


def run_master(campaign: Campaign, inputs: dict):
    """The master settings of one run: the campaign's, with its varied ``master.step_s`` and
    ``master.rtol`` applied.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    inputs : dict
        The run's varied inputs (:func:`sample_inputs`).

    Returns
    -------
    MasterSettings
    """
    changes = {{"master.step_s": "step", "master.rtol": "rtol"}[q]: x for q, x in inputs.items()
               if q.startswith("master.")}
    return dataclasses.replace(campaign.master, **changes) if changes else campaign.master


def check_steps(campaign: Campaign, table=None) -> None:
    """Raise :class:`CampaignError` if a run's fixed step would be refused
    (:func:`gsfmu.cosim.scenario_run.check_master`, the check ``gsfmu run`` makes): more steps
    than the bound over the stop time, or (with ``table``) a step above the table's smallest
    h_max, the controller's max_step.  The message names the key the step comes from and
    its value.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    table : GainTable, optional
        The gain table the controller will use.
    """
    from gsfmu.cosim.scenario_run import StepError, check_master
    key = next((f"{section}.master.step_s" for section, varied in (("grid", campaign.grid), ("random", campaign.random))
                if "master.step_s" in varied), "master.step_s")
    checked = set()
    for inputs in sample_inputs(campaign):
        master = run_master(campaign, inputs)
        if master.step in checked:
            continue
        checked.add(master.step)
        try:
            check_master(campaign.scenario, master, table)
        except StepError as exc:
            raise CampaignError(f"{campaign.source}: {key} = {master.step:g}: {exc}", campaign.source, key) from None


def tasks(campaign: Campaign, base_plant: dict | None = None) -> list[dict]:
    """One task per run: ``{"index", "inputs", "overrides", "master"}``; ``overrides`` are
    the plant FMU's parameter values (absolute), computed from the scenario's plant
    parameters (``cosim.prepare``) so the worker only co-simulates.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    base_plant : dict, optional
        The scenario's plant parameters (default: from :func:`gsfmu.cosim.wiring.prepare`).

    Returns
    -------
    list of dict
    """
    if base_plant is None:
        from gsfmu.cosim.wiring import prepare
        base_plant = prepare(campaign.scenario).plant
    out = []
    for i, inputs in enumerate(sample_inputs(campaign)):
        plant, factors = {}, {}
        for q, x in inputs.items():
            group, name = q.split(".", 1)
            if group == "current":
                key = {"speed_m_s": "current.speed", "direction_deg": "current.direction",
                       "w_body_m_s": "current.w"}[name]
                plant[key] = math.radians(x) if name == "direction_deg" else x
            elif group == "initial":
                key = {"north_offset_m": "initial.p.x", "east_offset_m": "initial.p.y",
                       "down_offset_m": "initial.p.z", "heading_offset_deg": "initial.lambda.psi"}[name]
                plant[key] = base_plant[key] + (math.radians(x) if name == "heading_offset_deg" else x)
            elif group == "master":
                continue                  # the run's master settings: run_master
            else:
                factors[name] = x
        if factors:
            plant["perturbation"] = json.dumps(factors, sort_keys=True)
        out.append({"index": i, "inputs": inputs, "overrides": {"plant": plant}, "master": run_master(campaign, inputs)})
    return out
