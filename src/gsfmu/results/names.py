"""The names of summary.json's keys: every quantity's key ends in its unit, the scenario file's
where the file has it (``stop_time_s``, ``speed_m_s``, ``yaw_rate_deg_s``, ``gamma_deg``,
``course_offset_deg``, the ``[master]`` keys), else SI (``max_position_error_m``,
``h_mean_s``); the five inputs as ``delta_d_rad`` ... ``n_rpm``
(:data:`gsfmu.conventions.INPUT_UNITS`).  A campaign's runs.csv and campaign.json use the
same names."""
from gsfmu.conventions import INPUT_NAMES, INPUT_UNITS

INPUT_KEYS = {name: f"{name}_{unit}" for name, unit in zip(INPUT_NAMES, INPUT_UNITS)}   # delta_d -> delta_d_rad


def with_units(values: dict) -> dict:
    """Per-input values keyed by the names with units (:data:`INPUT_KEYS`).

    Parameters
    ----------
    values : dict
        ``{"delta_d": x, ..., "n": y}`` (any subset of the inputs).

    Returns
    -------
    dict
        ``{"delta_d_rad": x, ..., "n_rpm": y}``.
    """
    return {INPUT_KEYS[name]: value for name, value in values.items()}


def by_input(values: dict) -> dict:
    """The inverse of :func:`with_units`.

    Parameters
    ----------
    values : dict
        ``{"delta_d_rad": x, ..., "n_rpm": y}``.

    Returns
    -------
    dict
        ``{"delta_d": x, ..., "n": y}``.
    """
    names = {key: name for name, key in INPUT_KEYS.items()}
    return {names[key]: value for key, value in values.items()}
