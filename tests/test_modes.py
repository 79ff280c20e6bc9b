"""Modes of one design over many speeds (:mod:`jaxmoto.core.modes`) and the Whipple API over an
array of speeds, against NumPy eigenvalues of independently assembled state matrices and the
benchmark's published eigenvalues."""

import numpy as np
import pytest

import jaxmoto
from jaxmoto import whipple
from jaxmoto.core.modes import eigenvalue_sweep, modes, state_matrix_sweep, track_branches
from jaxmoto.whipple import WHIPPLE, meijaard_2007
from jaxmoto.whipple.matrices import state_space_kernel
from jaxmoto.yeh_chen.model import YEH_CHEN
from jaxmoto.yeh_chen.modes import mode_names

SPEEDS = np.array([0.3, 1.0, 2.5, 4.0, 5.0, 6.0, 8.0])


def _sorted(w):
    return np.take_along_axis(w, np.argsort(-w.real, axis=-1, kind="stable"), axis=-1)


def test_whipple_eigenvalues_of_an_array_of_speeds_are_one_call_equal_to_the_loop_and_to_numpy():
    p = meijaard_2007()
    got = np.asarray(whipple.eigenvalues(p, SPEEDS))
    assert got.shape == (len(SPEEDS), 4)
    loop = np.array([np.asarray(whipple.eigenvalues(p, v)) for v in SPEEDS])
    # The same kernel, vmapped: batched LAPACK may round differently, by ulps of the spectral radius.
    np.testing.assert_allclose(got, loop, rtol=0, atol=1e-13 * np.abs(loop).max())
    want = _sorted(np.array([np.linalg.eigvals(np.asarray(state_space_kernel(p, v)[0])) for v in SPEEDS]))
    # NumPy's and XLA's LAPACK on the same matrix: a few ulps of the spectral radius (~20 1/s).
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    with pytest.raises(ValueError, match="speed"):
        whipple.eigenvalues(p, np.array([1.0, -1.0]))


def test_generic_sweep_gives_the_published_benchmark_eigenvalues():
    # Meijaard et al. (2007), Table 2, v = 5 m/s: capsize, the weave pair, caster (14 decimals).
    w = np.asarray(eigenvalue_sweep(WHIPPLE, meijaard_2007(), [4.0, 5.0]))[1]
    want = np.array([-0.32286642900409, -0.77534188219585 + 4.46486771378823j,
                     -0.77534188219585 - 4.46486771378823j, -14.07838969279822])  # fmt: skip
    np.testing.assert_allclose(w, want, rtol=0, atol=1e-12)  # printed to 1e-14; 1e-12 leaves LAPACK room


@pytest.mark.parametrize(("model", "p", "control"), [
    (WHIPPLE, meijaard_2007(), "free"),
    (YEH_CHEN, jaxmoto.weir_125cc(), "free"),
    (YEH_CHEN, jaxmoto.weir_125cc(), "fixed"),
])  # fmt: skip
def test_mode_table_definitions(model, p, control):
    speeds = SPEEDS + (1.0 if model is YEH_CHEN else 0.0)
    m = modes(model, p, speeds, control)
    A = np.asarray(state_matrix_sweep(model, p, speeds, control))
    n = A.shape[-1]
    assert m.eigenvalues.shape == (len(speeds), n) and m.eigenvectors.shape == (len(speeds), n, n)
    for s in range(len(speeds)):
        lam, V = m.eigenvalues[s], m.eigenvectors[s]
        # A v = lambda v to rounding of |A| |v| (|v|_max = 1 by the normalisation)
        np.testing.assert_allclose(A[s] @ V, V * lam, atol=1e-10 * np.abs(A[s]).max())
        np.testing.assert_allclose(np.abs(V).max(axis=0), 1.0, rtol=1e-14)
        i = np.argmax(np.abs(V), axis=0)
        np.testing.assert_allclose(V[i, np.arange(n)].imag, 0.0, atol=1e-14)
    w = m.eigenvalues
    np.testing.assert_allclose(m.frequency_hz, np.abs(w.imag) / (2 * np.pi))
    np.testing.assert_allclose(m.damping_ratio, -w.real / np.abs(w))
    np.testing.assert_allclose(np.where(w.real > 0, m.time_to_double, 0), np.where(w.real > 0, np.log(2) / w.real, 0))
    np.testing.assert_allclose(np.where(w.real < 0, m.time_to_halve, 0), np.where(w.real < 0, -np.log(2) / w.real, 0))
    assert m.names is not None and m.names.shape == w.shape


def test_whipple_mode_names_follow_the_benchmark():
    m = modes(WHIPPLE, meijaard_2007(), [0.3, 5.0, 8.0])
    # 0.3 m/s: two unstable real roots that merge into the weave pair at 0.68 m/s, then capsize, caster.
    assert list(m.names[0]) == ["weave", "weave", "capsize", "caster"]
    assert list(m.names[1]) == ["capsize", "weave", "weave", "caster"]  # sorted by decreasing real part
    assert list(m.names[2]) == ["capsize", "weave", "weave", "caster"]  # capsize unstable above 6.02 m/s


def test_yeh_chen_mode_names_agree_with_its_own_sweep():
    speeds = np.array([2.0, 10.0, 30.0])
    for control in ("free", "fixed"):
        _, names = mode_names(jaxmoto.weir_125cc(), speeds, control)
        m = modes(YEH_CHEN, jaxmoto.weir_125cc(), speeds, control)
        assert m.names.tolist() == names.tolist()


def test_branch_tracking_follows_crossing_branches():
    t = np.linspace(-1, 1, 21)
    a, b = t + 0.1j, -t - 0.1j  # two lines that cross at t = 0, given in sorted (shuffled) order
    w = np.stack([np.where(t < 0, b, a), np.where(t < 0, a, b)], axis=1)
    perm = track_branches(w)
    tracked = np.take_along_axis(w, perm, axis=1)
    np.testing.assert_allclose(tracked[:, 0], b if w[0, 0] == b[0] else a)


def test_yeh_chen_eigenvalues_take_an_array_of_speeds():
    p = jaxmoto.weir_125cc()
    speeds = np.array([2.0, 10.0, 30.0])
    got = np.asarray(jaxmoto.eigenvalues(p, speeds, "free"))
    loop = np.array([np.asarray(jaxmoto.eigenvalues(p, U, "free")) for U in speeds])
    # batched and unbatched LAPACK on the same matrices: ulps of the spectral radius (~700 1/s at 2 m/s)
    np.testing.assert_allclose(got, loop, rtol=0, atol=1e-12 * np.abs(loop).max())
    with pytest.raises(ValueError):
        jaxmoto.eigenvalues(p, [1.0, -1.0], "free")
