"""State orders, units and sign conventions, written down once.

Every module refers here instead of restating them.

Frames
    NED inertial frame {I} (x north, y east, z **down**); body frame {B} with x forward,
    y starboard, z down, origin at the centre of buoyancy.  Euler angles are ZYX:
    lambda = [phi, theta, psi] (roll, pitch, yaw), theta > 0 nose up.

Paper notation (Silvestre, Pascoal & Kaminer 2002) and code names
    ===================  =============================  ==========================
    paper                 code                           meaning
    ===================  =============================  ==========================
    v = [u, v, w]         ``nu[0:3]``                    body linear velocity, m/s
    omega = [p, q, r]     ``nu[3:6]``                    body angular velocity, rad/s
    x_dyn = [v; omega]    ``nu``                         6 dynamic states
    p = [x, y, z]         ``x[6:9]``                     NED position, m
    lambda                ``x[9:12]``                    Euler angles, rad
    x_kin = [p; lambda]   ``x[6:12]``                    6 kinematic states
    R(lambda), Q(lambda)  ``rotation``, ``euler_rate``   p_dot = R v, lambda_dot = Q omega
    S(a)                  ``skew``                       S(a) b = a x b
    eta = [V, psi_dot,    ``Eta(speed, yaw_rate,         trim / scheduling parameter
    gamma]                gamma)``                       (SI inside: m/s, rad/s, rad)
    ===================  =============================  ==========================

Full plant state (12): ``x = [u, v, w, p, q, r, x_n, y_n, z_n, phi, theta, psi]``.

Inputs (5), the paper's order: ``u = [delta_d, delta_b, delta_s, delta_r, n]``
    delta_d  differential bow/stern planes, rad (> 0 gives a positive roll moment)
    delta_b  common bow planes, rad (> 0: upward force at the bow)
    delta_s  common stern planes, rad (> 0: nose down, the vehicle dives)
    delta_r  rudder, rad (> 0: force to starboard at the stern, the vehicle turns to
             port, r < 0)
    n        propeller speed, rpm (> 0: forward thrust)
    Port bow plane = delta_b + delta_d, starboard bow plane = delta_b - delta_d.

Flight-path angle
    gamma > 0 is **climbing**: z_dot = -V sin(gamma) (paper eq. 26; z is down).

Error coordinates (paper eq. 31 / 59), state order ``[dv, domega, dp_E, dlambda_E]``
    v_E = v - v_C, omega_E = omega - omega_C, p_E = R^T (p - p_C) (body frame),
    lambda_E = arg(R_C^T R) (eq. 31) or Q(lambda)^-1 (lambda - lambda_C) (eq. 59).
"""

STATE_NAMES = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
INPUT_NAMES = ("delta_d", "delta_b", "delta_s", "delta_r", "n")
INPUT_UNITS = ("rad", "rad", "rad", "rad", "rpm")
ERROR_STATE_NAMES = ("du", "dv", "dw", "dp", "dq", "dr",
                     "px_E", "py_E", "pz_E", "phi_E", "theta_E", "psi_E")

# Index constants for readability.
DELTA_D, DELTA_B, DELTA_S, DELTA_R, N_PROP = range(5)
