"""A linear single-track ("bicycle") car model with linear tyres, as a jaxmoto model.

States: lateral velocity v (m/s) and yaw rate r (rad/s) of the body, at constant forward speed
U (m/s).  With cornering stiffnesses Cf, Cr (N/rad) at distances a, b (m) ahead of and behind
the mass centre, mass m (kg) and yaw inertia Iz (kg m^2):

    m  v' = -(Cf + Cr)/U v - ((a Cf - b Cr)/U + m U) r
    Iz r' = -(a Cf - b Cr)/U v - (a^2 Cf + b^2 Cr)/U r

det of the right-hand side is Cf Cr L^2 / U^2 - m (a Cf - b Cr) (L = a + b), so an oversteering
car (a Cf > b Cr) has a real eigenvalue through zero at the critical speed
U_crit = L sqrt(Cf Cr / (m (a Cf - b Cr))); its trace is always negative (no oscillatory loss).
"""

import jax.numpy as jnp

import jaxmoto


def descriptor(p, control):
    """``M x' = (A_m1 / U + A_1 U) x`` on x = (v, r)."""
    del control  # one control
    m, Iz, a, b, Cf, Cr = p["m"], p["Iz"], p["a"], p["b"], p["Cf"], p["Cr"]
    M = jnp.array([[m, 0.0], [0.0, Iz]])
    A_m1 = -jnp.array([[Cf + Cr, a * Cf - b * Cr], [a * Cf - b * Cr, a**2 * Cf + b**2 * Cr]])
    A_1 = jnp.array([[0.0, -m], [0.0, 0.0]])
    return M, {-1: A_m1, 1: A_1}


SINGLE_TRACK = jaxmoto.LinearModel(
    name="single_track",
    parameters={
        "m": (1500.0, "kg", "vehicle mass"),
        "Iz": (2500.0, "kg m^2", "yaw inertia about the mass centre"),
        "a": (1.2, "m", "mass centre to front axle"),
        "b": (1.4, "m", "mass centre to rear axle"),
        "Cf": (80000.0, "N/rad", "front axle cornering stiffness"),
        "Cr": (60000.0, "N/rad", "rear axle cornering stiffness"),
    },
    states=("v", "r"),
    descriptor=descriptor,
    domains=dict.fromkeys(("m", "Iz", "a", "b", "Cf", "Cr"), "positive"),
    critical_speeds={"divergence": jaxmoto.CriticalSpeed("default", "divergence", +1, "U_crit: oversteer limit")},
    reference="textbook linear single-track model (e.g. Mitschke & Wallentowitz, Dynamik der Kraftfahrzeuge)",
)


def critical_speed(m, a, b, Cf, Cr):
    """The closed form U_crit = L sqrt(Cf Cr / (m (a Cf - b Cr))), m/s (NaN if understeering)."""
    over = a * Cf - b * Cr
    return (a + b) * (Cf * Cr / (m * over)) ** 0.5 if over > 0 else float("nan")
