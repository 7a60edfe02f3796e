"""Robustness campaigns: many co-simulations of one scenario, in parallel on Dask distributed.

A campaign file (TOML) names a base scenario and the quantities it varies, on a grid
and/or as seeded random samples; every run is the base scenario's co-simulation (the
three FMUs, the fmpy master of :mod:`gsfmu.cosim.run`) with plant parameter overrides.  The
controller keeps its nominal design: perturbations reach the plant FMU only (its
``perturbation`` parameter), which is the point of a robustness study.

Schema (units in the key names, like scenario files; key paths in messages are written
as here)::

    ======================  =======  =====  ===========  ==========================================
    key                     type     unit   default      allowed
    ======================  =======  =====  ===========  ==========================================
    name                    string   -      file stem    letters, digits, ``_ . -``; <= 64 chars
    description             string   -      ""           any
    scenario                string   -      required     path of the base scenario file, relative to
                                                         the campaign file
    stop_time_s             number   s      scenario's   > 0; a shorter (or longer) run: the segments
                                                         starting at or after it are dropped
    seed                    integer  -      0            >= 0; numpy ``default_rng(seed)``
    samples                 integer  -      0            0 .. 100000 random draws per grid point;
                                                         >= 1 when [random] is not empty
    [master]                table    -      scenario's   overrides of the scenario's [master] keys
                                                         (mode, step_s, rtol, atol_m, atol_rad,
                                                         min_step_s, max_step_s), same rules
    [grid]                  table    -      {}           QUANTITY = [values, ...] (1 .. 10000 values):
                                                         the full factorial product, the key written
                                                         last varying fastest
    [random]                table    -      {}           QUANTITY = {uniform = [low, high]} or
                                                         {normal = [mean, std]} (std >= 0); drawn
                                                         for every run, quantity by quantity in the
                                                         order written (reordering changes draws)
    [failure]               table    -      {}           when a run counts as failed (criteria
                                                         tied to the vehicle of gsfmu.model.params: its
                                                         body length L = 5.3 m)
    failure.max_position_error_m   number  m  L = 5.3    > 0; lost track: |p - p_R| above it at any
                                                         time (a non-finite value always fails)
    failure.end_error_m            number  m  L/10       > 0; not back on the path: |p - p_R| at a
                                                         segment's end above it
    failure.max_saturation_s       number  s  (unset)    > 0; also fail a run whose command stays
                                                         at its actuator limit (gsfmu.model.params.
                                                         InputLimits) longer than this without
                                                         interruption; unset: saturation is a
                                                         warning only (column ``warning``)
    ======================  =======  =====  ===========  ==========================================

QUANTITY (a quantity may be in [grid] or in [random], not both; TOML dotted keys, e.g.
``current.direction_deg = [0, 90]`` or ``plant.Zds = {uniform = [0.9, 1.1]}``)::

    current.speed_m_s         m/s  horizontal current speed, >= 0 (replaces the scenario's)
    current.direction_deg     deg  NED direction the current flows to (replaces the scenario's)
    current.w_body_m_s        m/s  vertical body-axis component (replaces the scenario's)
    initial.north_offset_m    m    added to the vehicle's initial position (NED x)
    initial.east_offset_m     m    added to the initial position (NED y)
    initial.down_offset_m     m    added to the initial position (NED z, > 0 deeper)
    initial.heading_offset_deg deg added to the initial heading
    master.step_s             s    > 0: fixed step (fixed mode) or initial step (variable mode,
                                   within [min_step_s, max_step_s])
    master.rtol               -    0 < rtol < 1 (variable mode)
    plant.NAME                -    relative factor > 0 on the plant only: a hydrodynamic
                                   coefficient of gsfmu.model.params (Zds, Nr, Yv, ...), ``mass`` (W
                                   and B together: the vehicle stays neutrally buoyant),
                                   ``buoyancy`` (B alone), ``Ix``, ``Iy``, ``Iz``

The runs: every grid point (one point when [grid] is empty) times ``samples`` draws (one
run per grid point when ``samples`` is 0).  Random bounds are checked against the
quantity's range (a normal distribution of a bounded quantity must keep mean - 5 std in
range; a draw outside it still fails that run, with its reason).

Every problem raises :class:`CampaignError` (a :class:`gsfmu.scenario.scenario.ScenarioError`)
naming the file, the key path, the value and what is allowed.

Results (:func:`write_results`): ``runs.csv`` (a row per run: index, the varied inputs,
status, cause (the failed criteria, codes of :data:`CAUSES`), reason, warning (every
command that reached an actuator limit: which limit, when, how long) and the summary
figures), ``campaign.json`` (aggregates) and ``figures/``.  An unknown quantity name is an
error that lists the valid names and suggests the closest.

The package: :mod:`.spec` (the file format, on the shared :mod:`gsfmu.scenario.schema` reader
that scenarios use), :mod:`.tasks` (the runs and the FMU parameters each sets),
:mod:`.engine` (one run, all runs in series, or on Dask), :mod:`.results` (a run's row of
figures of merit, aggregation, files) and :mod:`.figures`.
"""
from gsfmu.campaign.engine import KILLED_WORKER_RETRIES, execute, run_one, run_serial
from gsfmu.campaign.figures import figures
from gsfmu.campaign.results import SUMMARY_KEYS, TIMING_KEYS, aggregate, summarize, write_results
from gsfmu.campaign.spec import (
                   CAUSES,
                   ERROR_CAUSES,
                   MAX_RUNS,
                   TRAJECTORY_POINTS,
                   Campaign,
                   CampaignError,
                   Distribution,
                   Failure,
                   Quantity,
                   load_campaign,
                   parse_campaign,
)
from gsfmu.campaign.tasks import check_steps, run_master, sample_inputs, tasks

__all__ = ["CAUSES", "ERROR_CAUSES", "KILLED_WORKER_RETRIES", "MAX_RUNS", "SUMMARY_KEYS", "TIMING_KEYS", "TRAJECTORY_POINTS",
           "Campaign", "CampaignError", "Distribution", "check_steps", "Failure", "Quantity", "aggregate", "execute", "figures",
           "load_campaign", "parse_campaign", "run_master", "run_one", "run_serial", "sample_inputs", "summarize", "tasks",
           "write_results"]
