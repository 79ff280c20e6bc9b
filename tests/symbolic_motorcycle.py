"""Independent Kane's-method derivation of the Yeh & Chen (1990) motorcycle (test helper).

This module builds the model from its *geometric* description only -- frames, points,
bodies, applied forces -- with :mod:`sympy.physics.mechanics`, keeps the full nonlinear
three-dimensional kinematics, forms Kane's equations ``Fr + Fr* = 0`` for the generalised
speeds ``(v, r, phi', delta')`` and linearises them about straight running.  It shares no
code and no hand-derived coefficient with :mod:`jaxmoto.yeh_chen.equations`; it is used by
``tests/test_symbolic_derivation.py``.

Geometry (the paper's axes: x forward, y to the right, z down)
---------------------------------------------------------------
* ``N`` inertial, ``N.z`` down, ground ``z = 0``.  ``E``: yaw ``psi`` about ``N.z``;
  ``w_E = r N.z``.  O on the ground, ``v_O = U E.x + v E.y`` (U prescribed).
* ``R``: roll ``phi`` about ``E.x`` (the ground line through O).  Rear-frame mass centre
  ``C2 = O - h2 R.z``, mass ``m2``, central inertia ``inertia(R, Ix, Iy2, Iz, izx=Ixz)``.
* Rear wheel centre ``O - b R.x - Rr R.z``; massless spin rotors (rear wheel ``iyy2``,
  flywheel ``iyy3``) with angular velocities ``w_R - U/Rr R.y`` and ``w_R - xi U/Rr R.y``.
* ``T``: twist ``theta`` (a constant input) about ``R.x`` through ``Q = O - hb R.z``.
* Steering axis ``s = sin(eps) T.x + cos(eps) T.z`` through
  ``G = Q + (a + t/cos eps) T.x + hb T.z``; ``F``: steer ``delta`` about ``s``.
* Front-frame mass centre ``C1 = G + (k - a - t/cos eps) F.x - h1 F.z``, mass ``m1``, central
  inertia ``Izz1 s|s + Ixx1 p|p + Iyy1 F.y|F.y`` with ``p = cos(eps) F.x - sin(eps) F.z``.
* Front wheel centre ``W = G - (t/cos eps) F.x - Rf F.z``, massless spin rotor ``iyy1`` with
  angular velocity ``w_F - U/Rf F.y``.
* Contact points: the lowest point of each disc,
  ``P = centre + R_wheel * unit(N.z - (N.z . n) n)`` with ``n`` the wheel's axle (F.y, R.y).

Forces: gravity ``m_i g N.z``; normal forces ``Z1 N.z`` on F at P1 and
``Z2 N.z = (-(m1 + m2) g - Z1) N.z`` on R at P2; tyre side forces ``Y_i E.y`` with
``Y_i = Ca_i alpha_i + Cg_i gamma_i``, camber ``gamma_i = n_i . N.z``, slip
``alpha_i = atan(l.E.y / l.E.x) - (dP_i/dt . E.y) / U`` where ``l = n_i x N.z`` is the
wheel's ground line and ``dP_i/dt`` the velocity of the *geometric* contact point;
steering torque ``tau s`` on F (reaction on R) and damper ``-B delta' s`` on F (reaction on R).
Forces act on the body-fixed point coincident with the application point.
"""

from __future__ import annotations

import functools

import sympy as sm
import sympy.physics.mechanics as me

#: Parameter symbols of the symbolic model (the jaxmoto names), plus the forward speed.
PARAM_NAMES = ("a b B Ca1 Ca2 Cg1 Cg2 hb h1 h2 Ix Ixz Iz Ixx1 Izz1 iyy1 iyy2 iyy3 k m1 m2 Rf Rr t Z1 xi eps g").split()


@functools.cache
def derive():
    """Kane's equations, linearised.  Returns a dict of sympy matrices and symbols.

    ``f`` is the 4-vector ``Fr + Fr*`` (nonlinear) written in plain symbols; the linear
    coefficient matrices are of ``-(Fr + Fr*)`` (jaxmoto's row sign, M positive definite):

    ``M w' + C w + K q = F u`` with ``w = (v, r, phi', delta')``, ``q = (phi, delta)``,
    ``u = (tau, theta)``.  ``const`` is ``-(Fr + Fr*)`` at the reference state (must vanish),
    ``Iy2``/``Iyy1`` are the extra inertia symbols that must drop out, and ``F_delta`` is the
    column ``d(Fr + Fr*)/d delta`` (the fixed-control delta input).
    """
    P = {n: sm.Symbol(n, real=True) for n in PARAM_NAMES}
    a, b, B = P["a"], P["b"], P["B"]
    hb, h1, h2, k, t, eps = P["hb"], P["h1"], P["h2"], P["k"], P["t"], P["eps"]
    m1, m2, g, Z1 = P["m1"], P["m2"], P["g"], P["Z1"]
    Rf, Rr, xi = P["Rf"], P["Rr"], P["xi"]
    U = sm.Symbol("U", positive=True)
    theta, tau = sm.symbols("theta tau", real=True)
    Iy2, Iyy1 = sm.symbols("Iy2 Iyy1", real=True)  # must drop out of the linear equations

    psi, phi, delta = me.dynamicsymbols("psi phi delta")
    v, r, p, d = me.dynamicsymbols("v r p d")  # p = phi', d = delta'
    speeds = [v, r, p, d]
    t_ = me.dynamicsymbols._t
    kde = {psi.diff(t_): r, phi.diff(t_): p, delta.diff(t_): d}

    # ---- frames -------------------------------------------------------------------
    N = me.ReferenceFrame("N")
    E = N.orientnew("E", "Axis", [psi, N.z])
    E.set_ang_vel(N, r * N.z)
    R = E.orientnew("R", "Axis", [phi, E.x])
    R.set_ang_vel(E, p * E.x)
    T = R.orientnew("T", "Axis", [theta, R.x])  # theta constant: T is fixed in R
    s_axis = sm.sin(eps) * T.x + sm.cos(eps) * T.z
    F = T.orientnew("F", "Axis", [delta, s_axis])
    F.set_ang_vel(T, d * s_axis)

    # ---- points -------------------------------------------------------------------
    O = me.Point("O")
    O.set_vel(N, U * E.x + v * E.y)
    C2 = O.locatenew("C2", -h2 * R.z)
    C2.v2pt_theory(O, N, R)
    Wr = O.locatenew("Wr", -b * R.x - Rr * R.z)
    Wr.v2pt_theory(O, N, R)
    Q = O.locatenew("Q", -hb * R.z)
    Q.v2pt_theory(O, N, R)
    G = Q.locatenew("G", (a + t / sm.cos(eps)) * T.x + hb * T.z)
    G.v2pt_theory(O, N, T)
    C1 = G.locatenew("C1", (k - a - t / sm.cos(eps)) * F.x - h1 * F.z)
    C1.v2pt_theory(G, N, F)
    W = G.locatenew("W", -(t / sm.cos(eps)) * F.x - Rf * F.z)

    def lowest_point(centre_pos, axle, radius):
        down = N.z - N.z.dot(axle) * axle
        return centre_pos + radius * down / down.magnitude()

    r_O_P1 = lowest_point(W.pos_from(O), F.y, Rf)
    r_O_P2 = lowest_point(Wr.pos_from(O), R.y, Rr)
    # body-fixed points coincident with the contact points (where the forces act)
    P1 = O.locatenew("P1", r_O_P1)
    P1.set_vel(N, G.vel(N) + F.ang_vel_in(N).cross(P1.pos_from(G)))
    P2 = O.locatenew("P2", r_O_P2)
    P2.set_vel(N, O.vel(N) + R.ang_vel_in(N).cross(r_O_P2))

    # velocities of the geometric contact points: time derivatives of their positions
    def geometric_velocity(r_O_P):
        return (O.vel(N) + r_O_P.dt(N)).subs(kde)

    # ---- tyre forces ----------------------------------------------------------------
    def side_force(axle, r_O_P, Ca, Cg):
        gamma = axle.dot(N.z)
        line = axle.cross(N.z)
        heading = sm.atan(line.dot(E.y) / line.dot(E.x))
        alpha = heading - geometric_velocity(r_O_P).dot(E.y) / U
        return Ca * alpha + Cg * gamma

    Y1 = side_force(F.y, r_O_P1, P["Ca1"], P["Cg1"])
    Y2 = side_force(R.y, r_O_P2, P["Ca2"], P["Cg2"])
    Z2 = -(m1 + m2) * g - Z1
    steer_torque = (tau - B * d) * s_axis

    loads = [  # (velocity of the point / angular velocity of the body, force / torque)
        (C1.vel(N), m1 * g * N.z),
        (C2.vel(N), m2 * g * N.z),
        (P1.vel(N), Z1 * N.z + Y1 * E.y),
        (P2.vel(N), Z2 * N.z + Y2 * E.y),
        (F.ang_vel_in(N), steer_torque),
        (R.ang_vel_in(N), -steer_torque),
    ]

    # ---- bodies: (mass, velocity of mass centre, angular velocity, central inertia) ----
    w_R, w_F = R.ang_vel_in(N), F.ang_vel_in(N)
    p_axis = sm.cos(eps) * F.x - sm.sin(eps) * F.z
    s_F = sm.sin(eps) * F.x + sm.cos(eps) * F.z  # the steering axis, fixed in F too
    I_front = P["Izz1"] * (s_F | s_F) + P["Ixx1"] * (p_axis | p_axis) + Iyy1 * (F.y | F.y)
    bodies = [
        (m2, C2.vel(N), w_R, me.inertia(R, P["Ix"], Iy2, P["Iz"], izx=P["Ixz"])),
        (m1, C1.vel(N), w_F, I_front),
        (0, None, w_R - U / Rr * R.y, P["iyy2"] * (R.y | R.y)),
        (0, None, w_R - xi * U / Rr * R.y, P["iyy3"] * (R.y | R.y)),
        (0, None, w_F - U / Rf * F.y, P["iyy1"] * (F.y | F.y)),
    ]

    # ---- Kane's equations Fr + Fr* ---------------------------------------------------
    fr = [sm.S.Zero] * 4
    for vel, load in loads:
        for i, ui in enumerate(speeds):
            fr[i] += vel.diff(ui, N).dot(load)
    for mass, vel, omega, inertia in bodies:
        alpha = omega.dt(N).subs(kde)
        torque = -(alpha.dot(inertia) + omega.cross(inertia.dot(omega)))
        force = -mass * vel.dt(N).subs(kde) if vel is not None else None
        for i, ui in enumerate(speeds):
            fr[i] += omega.diff(ui, N).dot(torque)
            if force is not None:
                fr[i] += vel.diff(ui, N).dot(force)

    # ---- plain symbols, then first-order Taylor expansion -----------------------------
    qs = sm.symbols("phi delta", real=True)
    us = sm.symbols("v r phid deltad", real=True)
    uds = sm.symbols("vd rd phidd deltadd", real=True)
    to_plain = {ui.diff(t_): udi for ui, udi in zip(speeds, uds, strict=True)}
    to_plain.update(dict(zip(speeds, us, strict=True)))
    to_plain.update({phi: qs[0], delta: qs[1], psi: sm.Symbol("psi", real=True)})
    f = sm.Matrix([me.msubs(fi, to_plain) for fi in fr])
    leftover = set().union(*(fi.atoms(sm.Derivative) for fi in f))
    assert not leftover, leftover

    small = (*qs, *us, *uds, theta, tau)
    zero = dict.fromkeys(small, 0)

    def first_order(expr, x):
        # d expr / dx at the reference state = derivative of the restriction to the x axis
        restricted = expr.xreplace({y: 0 for y in small if y is not x})
        return restricted.diff(x).xreplace({x: 0})

    def jac(xs):
        return sm.Matrix(4, len(xs), lambda i, j: -first_order(f[i], xs[j]))

    return {
        "params": P,
        "U": U,
        "extra_inertias": (Iy2, Iyy1),
        "f": f,
        "const": -f.xreplace(zero),
        "M": jac(uds),
        "C": jac(us),
        "K": jac(qs),
        "F": -jac((tau, theta)),
        "F_delta": -jac((qs[1],)),
        "psi": sm.Symbol("psi", real=True),
    }


@functools.cache
def numeric_matrices():
    """One lambdified function ``(params dict, U) -> dict of float64 arrays``.

    The arrays are the free-control ``M, C, K, F`` (4x4, 4x4, 4x2, 4x2) and ``const``
    (4x1).  Every parameter symbol of :data:`PARAM_NAMES` is an argument; the extra inertia
    symbols and the heading psi are arguments too, so that a test can show they drop out.
    """
    import numpy as np

    D = derive()
    args = [D["params"][n] for n in PARAM_NAMES] + [D["U"], D["psi"], *D["extra_inertias"]]
    names = ("M", "C", "K", "F", "const")
    fn = sm.lambdify(args, [D[n] for n in names], modules="numpy", cse=True)

    def evaluate(values, U, psi=0.0, Iy2=1.0, Iyy1=1.0):
        args = [float(values[n]) for n in PARAM_NAMES]
        out = fn(*args, float(U), float(psi), float(Iy2), float(Iyy1))
        return {n: np.array(m, dtype=np.float64) for n, m in zip(names, out, strict=True)}

    return evaluate
