"""Parameter pytree, Table 1, consistency and validity codes."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmoto
from jaxmoto import Validity
from jaxmoto.yeh_chen import Params
from jaxmoto.yeh_chen.params import PARAMETER_NAMES, WEIR_125CC

ISSUE_FIELDS = "a b B Ca1 Ca2 Cg1 Cg2 c1 H hb h1 h2 Ix Ixz Iz Ixx1 Izz1 iyy1 iyy2 iyy3 j k m1 m2 Rf Rr t Z1 xi eps g"


def test_fields_are_the_papers_symbols_in_table_order():
    assert PARAMETER_NAMES == tuple(ISSUE_FIELDS.split())
    assert [f.name for f in jaxmoto.yeh_chen.PARAMETERS] == list(PARAMETER_NAMES)
    assert all(info.unit and info.meaning for info in jaxmoto.yeh_chen.PARAMETERS)


def test_weir_125cc_reproduces_table_1_as_printed():
    p = jaxmoto.weir_125cc()
    # Values transcribed from Table 1 of the paper (../shared/MODEL.md), g added.
    assert (p.m1, p.m2, p.Z1, p.eps, p.Ixz, p.c1, p.H) == (21.9, 160.5, -582.7, 0.4745, -6.92, 0.0213, 0.68)
    assert p.to_dict() == WEIR_125CC
    # Every value, typed in again from MODEL.md's Table 1 (not read from the library), so a
    # mistyped entry in jaxmoto.yeh_chen.params fails here; no other test would notice it, since the
    # symbolic derivation and the paper checks start from the library's own values.
    table_1 = {
        "a": 0.908, "b": 0.311, "B": 0.0, "Ca1": 11031, "Ca2": 12410, "Cg1": 636, "Cg2": 1036,
        "c1": 0.0213, "H": 0.68, "hb": 0.748, "h1": 0.567, "h2": 0.695, "Ix": 19.8, "Iz": 15.36,
        "Ixz": -6.92, "Ixx1": 2.22, "Izz1": 0.4067, "iyy1": 0.31, "iyy2": 0.38, "iyy3": 0.0054,
        "j": 0.181, "k": 0.732, "m1": 21.9, "m2": 160.5, "Rf": 0.3078, "Rr": 0.3018, "t": 0.0793,
        "Z1": -582.7, "xi": 9.9, "eps": 0.4745, "g": 9.81,
    }  # fmt: skip
    assert p.to_dict() == table_1


def test_unknown_parameter_name_is_an_error_naming_it():
    with pytest.raises(TypeError, match="'rake'"):
        jaxmoto.weir_125cc(rake=0.4)
    with pytest.raises(TypeError, match="'foo'"):
        jaxmoto.weir_125cc().replace(foo=1.0)


def test_params_are_immutable():
    p = jaxmoto.weir_125cc()
    with pytest.raises(AttributeError):
        p.m1 = 3.0


def test_params_is_a_pytree_with_one_leaf_per_symbol():
    p = jaxmoto.weir_125cc()
    leaves, tree = jax.tree_util.tree_flatten(p)
    assert len(leaves) == len(PARAMETER_NAMES)
    assert jax.tree_util.tree_unflatten(tree, leaves) == p


def test_any_field_may_be_an_array_for_vmap():
    t = jnp.linspace(0.04, 0.12, 5)
    p = jaxmoto.weir_125cc(t=t)
    axes = jaxmoto.weir_125cc(**{n: (0 if n == "t" else None) for n in PARAMETER_NAMES})
    A = jax.vmap(lambda q: jaxmoto.state_matrix(q, 10.0, "free"), in_axes=(axes,))(p)
    assert A.shape == (5, 6, 6)
    np.testing.assert_allclose(A[2], jaxmoto.state_matrix(jaxmoto.weir_125cc(t=float(t[2])), 10.0, "free"))


def test_consistent_recomputes_h_j_z1_from_masses_and_geometry():
    p = jaxmoto.yeh_chen.consistent(jaxmoto.weir_125cc())
    # MODEL.md: (m1 h1 + m2 h2)/M = 0.6797 m; statics give Z1 = -585.5 N; j = hb - h1.
    # MODEL.md's figures are hand-rounded to the last digit shown: allow 1.5 units of it.
    assert p.H == pytest.approx(0.6797, abs=1.5e-4)
    assert p.H == pytest.approx((21.9 * 0.567 + 160.5 * 0.695) / (21.9 + 160.5), rel=1e-14)  # the definition
    assert p.Z1 == pytest.approx(-585.5, abs=0.05)
    assert p.j == pytest.approx(0.748 - 0.567, abs=1e-15)
    assert p.c1 == 0.0213  # unchanged unless asked for


def test_consistent_c1_is_the_normal_trail_geometry():
    p = jaxmoto.yeh_chen.consistent(jaxmoto.weir_125cc(), fields=("c1",))
    assert p.c1 == pytest.approx(0.0233, abs=1.5e-4)  # MODEL.md, rounded by hand (0.023205)
    assert p.H == 0.68


def test_consistent_rejects_unknown_fields():
    with pytest.raises(ValueError, match="'m1'"):
        jaxmoto.yeh_chen.consistent(jaxmoto.weir_125cc(), fields=("m1",))


def test_consistent_z1_balances_pitch_moments_about_the_rear_contact():
    rng = np.random.default_rng(3)
    for _ in range(5):
        base = jaxmoto.weir_125cc(m1=rng.uniform(10, 40), k=rng.uniform(0.5, 1.0), b=rng.uniform(0.2, 0.5))
        p = jaxmoto.yeh_chen.consistent(base)
        # Moments about the rear contact: -Z1 (a + b) = m2 g b + m1 g (k + b).
        assert -p.Z1 * (p.a + p.b) == pytest.approx(p.g * (p.m2 * p.b + p.m1 * (p.k + p.b)), rel=1e-12)


@pytest.mark.parametrize(
    ("override", "code", "name"),
    [
        ({"m1": -1.0}, Validity.NONPOSITIVE_MASS, "m1"),
        ({"Izz1": 0.0}, Validity.NONPOSITIVE_INERTIA, "Izz1"),
        ({"iyy3": -0.1}, Validity.NONPOSITIVE_INERTIA, "iyy3"),
        ({"Ca2": 0.0}, Validity.NONPOSITIVE_STIFFNESS, "Ca2"),
        ({"Cg1": -5.0}, Validity.NONPOSITIVE_STIFFNESS, "Cg1"),
        ({"Rr": 0.0}, Validity.NONPOSITIVE_LENGTH, "Rr"),
        ({"eps": 1.6}, Validity.RAKE_OUT_OF_RANGE, "eps"),
        ({"Z1": 10.0}, Validity.FRONT_LOAD_NOT_NEGATIVE, "Z1"),
        ({"Ixz": 20.0}, Validity.INERTIA_NOT_POSITIVE_DEFINITE, "Ixz"),
        ({"B": -1.0}, Validity.NEGATIVE_DAMPING, "B"),
        ({"g": 0.0}, Validity.NONPOSITIVE_GRAVITY, "g"),
        ({"a": float("nan")}, Validity.NONFINITE, "a"),
    ],
)
def test_non_physical_parameters_get_their_reason_code_and_a_clear_error(override, code, name):
    p = jaxmoto.weir_125cc(**override)
    assert int(jaxmoto.validity(p)) == code
    with pytest.raises(ValueError, match=name):
        jaxmoto.state_matrix(p, 10.0, "free")


def test_singular_system_mass_matrix_is_invalid_not_nan():
    # H far from the mass distribution makes M H^2 exceed the roll inertia: eqs (1)-(4) have
    # no solution for the accelerations.
    p = jaxmoto.weir_125cc(H=3.0)
    assert int(jaxmoto.validity(p)) == Validity.INERTIA_NOT_POSITIVE_DEFINITE


def test_non_positive_speed_is_invalid_with_a_clear_error():
    p = jaxmoto.weir_125cc()
    assert int(jaxmoto.validity(p, 0.0)) == Validity.NONPOSITIVE_SPEED
    with pytest.raises(ValueError, match="U = "):
        jaxmoto.state_matrix(p, -3.0, "fixed")


def test_validity_is_a_mask_under_vmap_with_the_lowest_failing_code():
    m1 = jnp.array([21.9, -1.0, 21.9, 21.9])
    Z1 = jnp.array([-582.7, 5.0, 5.0, -582.7])
    U = jnp.array([5.0, 5.0, 5.0, -1.0])
    p = jaxmoto.weir_125cc(m1=m1, Z1=Z1)
    codes = jaxmoto.validity(p, U)
    assert codes.dtype == jnp.int8
    assert codes.tolist() == [0, Validity.NONPOSITIVE_MASS, Validity.FRONT_LOAD_NOT_NEGATIVE,
                              Validity.NONPOSITIVE_SPEED]  # fmt: skip


def test_float32_input_is_refused_with_a_clear_error():
    p = jaxmoto.weir_125cc(m1=np.float32(21.9))
    with pytest.raises(TypeError, match="float64"):
        jaxmoto.state_matrix(p, 10.0, "free")


def test_importing_jaxmoto_imports_neither_matplotlib_nor_rerun_nor_changes_x64():
    code = (
        "import sys, jax; import jaxmoto; "
        "assert 'matplotlib' not in sys.modules and 'rerun' not in sys.modules, sorted(sys.modules); "
        "assert not jax.config.jax_enable_x64"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_public_functions_refuse_to_run_without_x64():
    code = (
        "import jaxmoto\n"
        "try:\n    jaxmoto.state_matrix(jaxmoto.weir_125cc(), 10.0, 'free')\n"
        "except TypeError as e:\n    assert 'jax_enable_x64' in str(e); print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert out.stdout.strip() == "ok"


def test_params_from_dict_requires_every_field():
    d = dict(WEIR_125CC)
    del d["g"]
    with pytest.raises(TypeError, match="missing parameter"):
        Params.from_dict(d)


def test_a_batch_of_designs_at_the_single_point_api_is_a_clear_error():
    p = jaxmoto.weir_125cc(t=np.array([0.05, 0.08]))
    with pytest.raises(ValueError, match=r"one design expected .* t \(2,\)"):
        jaxmoto.state_matrix(p, 10.0, "free")
    assert jaxmoto.validity(p).shape == (2,)  # the batch API takes it


def test_validity_of_python_float_parameters_equals_that_of_float64_arrays():
    # ~ of a Python bool is -2 (true): every comparison must be an array before it is negated.
    p = jaxmoto.weir_125cc()
    assert int(jaxmoto.yeh_chen.model.YEH_CHEN.validity(p)) == 0
    assert int(jaxmoto.yeh_chen.model.YEH_CHEN.validity(p.replace(Ixz=-20.0))) == Validity.INERTIA_NOT_POSITIVE_DEFINITE
