"""Inputs and outputs of the model protocol: frequency response and exact simulation
(:mod:`jaxmoto.core.response`), checked against independent routes.

References: the built-ins' state-space (A, B) assembled by their own second-order routes
(``jaxmoto.yeh_chen.state_space`` for Yeh & Chen, ``state_space_kernel`` for Whipple, not the descriptor
the engine uses), solved by NumPy; a plug-in whose transfer function is known in closed form;
``scipy.linalg.expm`` plus the convolution integral by ``scipy.integrate.quad_vec``.
"""

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import jaxmoto
from jaxmoto.core.response import expm_unrolled, frequency_response, simulate
from jaxmoto.whipple import WHIPPLE, meijaard_2007
from jaxmoto.whipple.matrices import state_space_kernel
from jaxmoto.yeh_chen.model import YEH_CHEN

RNG = np.random.default_rng(20261221)
OMEGA = np.sort(RNG.uniform(0.1, 60.0, 7))  # rad/s, random: no frequency chosen to suit the code
SPEEDS = np.array([3.0, 8.0, 20.0])


def _mass_spring(m=2.0, k=50.0, c=0.3):
    """``m x'' + c U x' + k x = F``: G(i w) = 1 / (k - m w^2 + i w c U) from F to x (closed form)."""

    def descriptor(p, control):
        one = jnp.ones_like(p["m"])
        M = jnp.array([[1.0, 0.0], [0.0, 0.0]]) * one + jnp.array([[0.0, 0.0], [0.0, 1.0]]) * p["m"]
        A0 = jnp.array([[0.0, 1.0], [0.0, 0.0]]) * one - jnp.array([[0.0, 0.0], [1.0, 0.0]]) * p["k"]
        A1 = -jnp.array([[0.0, 0.0], [0.0, 1.0]]) * p["c"]
        return M, {0: A0, 1: A1}

    return jaxmoto.LinearModel(
        name="mass_spring",
        parameters={"m": (m, "kg", "mass"), "k": (k, "N/m", "stiffness"), "c": (c, "N s/m^2", "damping per speed")},
        states=("x", "x_dot"),
        descriptor=descriptor,
        domains={"m": "positive", "k": "positive", "c": "nonnegative"},
        inputs=lambda p, control: {"F": {0: jnp.array([0.0, 1.0])}},
        outputs=lambda p, control: {"x": jnp.array([1.0, 0.0])},
    )


SPRING = _mass_spring()


def _numpy_gain(A, B, w):
    return np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B)


def _yeh_chen_ab(U, control):
    A, B = jaxmoto.yeh_chen.state_space(jaxmoto.weir_125cc(), U, control)
    return np.asarray(A), np.asarray(B)


def _whipple_ab(U, control=None):
    A, B = state_space_kernel(meijaard_2007(), U)
    return np.asarray(A), np.asarray(B)


CASES = [
    pytest.param(YEH_CHEN, jaxmoto.weir_125cc(), "free", _yeh_chen_ab, id="yeh_chen-free"),
    pytest.param(YEH_CHEN, jaxmoto.weir_125cc(), "fixed", _yeh_chen_ab, id="yeh_chen-fixed"),
    pytest.param(WHIPPLE, meijaard_2007(), "free", _whipple_ab, id="whipple"),
]


@pytest.mark.parametrize(("model", "p", "control", "ab"), CASES)
def test_bode_magnitude_and_phase_match_numpy_solve_of_the_independent_state_space(model, p, control, ab):
    fr = frequency_response(model, p, SPEEDS, OMEGA, control=control)
    assert fr.response.shape == (len(SPEEDS), len(OMEGA), model.n_states(control), 2)
    assert fr.outputs == model.states[control]
    for s, U in enumerate(SPEEDS):
        A, B = ab(U, control)
        want = np.stack([_numpy_gain(A, B, w) for w in OMEGA])
        # The two routes (descriptor solved by LU at once, against M^-1 first then LU) differ by
        # rounding amplified by the condition of (i w I - A), up to ~1e4 near a lightly damped
        # mode: 1e-9 of the largest gain of each pair leaves a 1e2 margin over 1e4 * 1e-16 * 1e3.
        scale = np.max(np.abs(want), axis=0)
        err = np.abs(np.asarray(fr.response[s]) - want)
        assert np.all(err <= 1e-9 * scale), err.max()
        mag, phase = fr.magnitude[s], fr.phase_deg[s]
        big = np.abs(want) > 1e-6 * scale  # phase is defined where the gain is not a rounding zero
        np.testing.assert_allclose(mag, np.abs(want), rtol=1e-8, atol=1e-9 * scale.max())
        dphase = (phase - np.degrees(np.angle(want)) + 180.0) % 360.0 - 180.0  # unwrap offsets are 360k
        assert np.all(np.abs(dphase[big]) < 1e-6)


def test_frequency_response_of_a_plug_in_matches_its_closed_form():
    v = SPRING.reference_values
    fr = frequency_response(SPRING, v, SPEEDS, OMEGA)
    want = 1.0 / (v["k"] - v["m"] * OMEGA[None, :] ** 2 + 1j * OMEGA[None, :] * v["c"] * SPEEDS[:, None])
    assert fr.inputs == ("F",) and fr.outputs == ("x",)
    np.testing.assert_allclose(np.asarray(fr.response[:, :, 0, 0]), want, rtol=1e-12)  # 2x2: a few ulps


def _convolution(A, B, x0, u_pulse, T, t):
    """``x(t) = e^{At} x0 + int_0^{min(t,T)} e^{A(t-s)} B u ds`` for ``u = u_pulse`` on [0, T), 0 after."""
    out = []
    for ti in t:
        forced = np.zeros(A.shape[0])
        if ti > 0:
            hi = min(ti, T)
            forced = scipy.integrate.quad_vec(lambda s, ti=ti: scipy.linalg.expm(A * (ti - s)) @ (B @ u_pulse), 0.0, hi,
                                              epsabs=1e-13, epsrel=1e-12)[0]  # fmt: skip
        out.append(scipy.linalg.expm(A * ti) @ x0 + forced)
    return np.array(out)


@pytest.mark.parametrize(("model", "p", "control", "ab"), CASES)
def test_pulse_simulation_matches_expm_and_the_convolution_integral(model, p, control, ab):
    U, T = 8.0, 0.1  # a 0.1 s pulse; the grid hits T exactly so the hold is exact there
    t = np.concatenate([np.linspace(0.0, T, 11), np.linspace(T, 1.5, 30)[1:]])  # two step sizes
    n = model.n_states(control)
    x0 = np.zeros(n)
    x0[2] = 0.01  # a small initial lean: the free response is checked too
    u = np.zeros((t.size, 2))
    u[t < T - 1e-12, 0] = 1.0
    sim = simulate(model, p, U, t, u, x0=x0, control=control)
    A, B = ab(U, control)
    check = np.r_[1:11:3, 10, 11 : t.size : 5]  # during the pulse, at its end, after it
    want = _convolution(A, B, x0, np.array([1.0, 0.0]), T, t[check])
    # Both are exact to rounding: the step's exponential (Taylor to 2e-23 after scaling) and
    # quad_vec at 1e-12 relative; errors grow like |e^{At}| over 1.5 s, 1e-9 of the peak is ample.
    scale = np.max(np.abs(want), axis=0) + 1e-300
    err = np.abs(np.asarray(sim.x)[check] - want)
    assert np.all(err <= 1e-9 * scale), (err / scale).max()
    np.testing.assert_allclose(np.asarray(sim.y), np.asarray(sim.x))  # outputs default to the states


def test_simulation_over_speeds_and_named_inputs_of_a_plug_in():
    v = SPRING.reference_values
    t = np.linspace(0.0, 2.0, 41)
    sim = simulate(SPRING, v, SPEEDS, t, {"F": np.ones_like(t)})
    assert sim.x.shape == (len(SPEEDS), t.size, 2) and sim.y.shape == (len(SPEEDS), t.size, 1)
    for s, U in enumerate(SPEEDS):  # step response of m x'' + c U x' + k x = 1, by expm of the state matrix
        A = np.array([[0.0, 1.0], [-v["k"] / v["m"], -v["c"] * U / v["m"]]])
        b = np.array([0.0, 1.0 / v["m"]])
        want = [np.linalg.solve(A, (scipy.linalg.expm(A * ti) - np.eye(2)) @ b)[0] for ti in t]
        np.testing.assert_allclose(np.asarray(sim.y[s, :, 0]), want, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("norm", [1e-6, 0.3, 7.0, 300.0, 2e4])
def test_unrolled_expm_matches_scipy(norm):
    X = RNG.normal(size=(6, 6))
    X *= norm / np.abs(X).sum(axis=0).max()
    if norm > 100:  # keep exp(X) finite: shift the spectrum into the left half-plane (Gershgorin)
        X -= norm * np.eye(6)
    want = scipy.linalg.expm(X)
    # Scaling and squaring: relative error ~ s * eps * cond; 1e-11 of the norm of exp(X) covers s = 16.
    got = np.asarray(expm_unrolled(jnp.asarray(X)))
    np.testing.assert_allclose(got, want, atol=1e-11 * np.abs(want).max(), rtol=0)


def test_declared_io_and_errors():
    p = jaxmoto.weir_125cc()
    assert YEH_CHEN.input_terms(p, "free")[0] == ("tau", "theta")
    assert YEH_CHEN.input_terms(p, "fixed")[0] == ("delta", "theta")
    assert WHIPPLE.input_terms(meijaard_2007(), "free")[0] == ("T_phi", "T_delta")
    t = np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match="unknown input"):
        simulate(WHIPPLE, meijaard_2007(), 5.0, t, {"T_x": t})
    with pytest.raises(ValueError, match="speed"):
        frequency_response(WHIPPLE, meijaard_2007(), -1.0, 1.0)
    with pytest.raises(TypeError, match="float64"):
        frequency_response(SPRING, SPRING.reference_values, 5.0, np.float32(1.0))
    with pytest.raises(ValueError, match="inputs must be a function"):
        jaxmoto.LinearModel(name="x", parameters={"a": (1.0, "", "")}, states=("x",),
                            descriptor=lambda p, c: None, inputs={"F": 1})  # fmt: skip
    no_inputs = jaxmoto.LinearModel(name="x", parameters={"a": (1.0, "", "")}, states=("x",),
                                    descriptor=lambda p, c: (jnp.eye(1), {0: -jnp.eye(1) * p["a"]}))  # fmt: skip
    with pytest.raises(ValueError, match="declares no inputs"):
        frequency_response(no_inputs, {"a": 1.0}, 1.0, 1.0)


def test_a_declared_column_of_the_wrong_shape_is_named():
    import dataclasses

    bad = dataclasses.replace(SPRING, name="bad_spring", inputs=lambda p, c: {"F": {0: jnp.array([0.0, 1.0, 0.0])}})
    with pytest.raises(ValueError, match=r"F\[0\] \(3,\)"):
        frequency_response(bad, bad.reference_values, 5.0, 1.0)
