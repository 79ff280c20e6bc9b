"""The model protocol: a model written outside the package gets the whole engine (single-point
API, survey kernel, HDF5, CLI by import path), and the built-in models are instances of it."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmoto
from jaxmoto.core import analysis
from jaxmoto.core.extensions import Consistency, PerDesign, SteadyState
from jaxmoto.outputs.reader import open_survey
from jaxmoto.survey.registry import get_model, model_path
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SpecError, SurveySpec

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
sys.path.insert(0, str(EXAMPLES))
import single_track  # noqa: E402  (the README's worked example)

CAR = single_track.SINGLE_TRACK


def numpy_state_matrix(v, U):
    """The single-track state matrix typed in again from the equations (not from the descriptor)."""
    m, Iz, a, b, Cf, Cr = (v[k] for k in ("m", "Iz", "a", "b", "Cf", "Cr"))
    return np.array([[-(Cf + Cr) / (m * U), -(a * Cf - b * Cr) / (m * U) - U],
                     [-(a * Cf - b * Cr) / (Iz * U), -(a**2 * Cf + b**2 * Cr) / (Iz * U)]])  # fmt: skip


def test_generic_api_gives_the_closed_form_critical_speed_and_lapack_eigenvalues():
    v = CAR.reference_values
    want = single_track.critical_speed(v["m"], v["a"], v["b"], v["Cf"], v["Cr"])  # 42.458 m/s
    got = analysis.critical_speeds(CAR, v, (1.0, 80.0))["divergence"]
    # Regula falsi on det A refines the root to round-off; 1e-9 m/s is far above it.
    assert got == pytest.approx(want, abs=1e-9)
    assert analysis.stable_intervals(CAR, v, speed_range=(1.0, 80.0)) == [pytest.approx((1.0, want), abs=1e-9)]
    for U in (5.0, 30.0, 60.0):
        lam = np.sort_complex(np.asarray(analysis.eigenvalues(CAR, v, U)))
        np.testing.assert_allclose(lam, np.sort_complex(np.linalg.eigvals(numpy_state_matrix(v, U))), rtol=1e-12)
        np.testing.assert_allclose(analysis.state_matrix(CAR, v, U), numpy_state_matrix(v, U), rtol=1e-13)
    assert analysis.classify(CAR, v, 30.0) == jaxmoto.StabilityClass.STABLE
    assert analysis.classify(CAR, v, 60.0) == jaxmoto.StabilityClass.DIVERGENT


def test_a_model_outside_the_package_is_surveyed_through_the_cli_by_import_path(tmp_path):
    spec = tmp_path / "car.toml"
    spec.write_text("""
name = "car"
model = "single_track:SINGLE_TRACK"
[speeds]
start = 5.0
stop = 80.0
count = 16
[sampling]
method = "grid"
[parameters]
Cr = { values = [50000.0, 60000.0, 70000.0] }   # the last one understeers: no critical speed
a = { values = [1.1, 1.2] }
""")
    out = tmp_path / "car.h5"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(EXAMPLES), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-m", "jaxmoto", "survey", str(spec), "--out", str(out), "--no-progress"],
                          capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = open_survey(out)
    assert r.attrs["model"] == "single_track" and json.loads(r.attrs["survey"])["model"] == "single_track:SINGLE_TRACK"
    v = CAR.reference_values
    for i in range(6):
        d = {k: float(r.designs[k][i]) for k in CAR.parameter_names}
        want = single_track.critical_speed(d["m"], d["a"], d["b"], d["Cf"], d["Cr"])
        got = float(r.designs["critical_speed"]["divergence"][i])
        assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(want, abs=1e-9), (i, d)
        # Classes against LAPACK on the typed-in matrices: stable below U_crit, divergent above.
        for j, U in enumerate(r.points["speed"]):
            lam = np.linalg.eigvals(numpy_state_matrix(d, U))
            assert r.points["class"]["default"][i, j] == (1 if lam.real.max() > 0 else 0), (i, U)
    understeer = r.designs["Cr"] == 70000.0
    assert understeer.sum() == 2 and np.isnan(r.designs["critical_speed"]["divergence"][understeer]).all()
    del v


def test_a_survey_spec_takes_the_model_object_and_names_it_by_import_path(tmp_path):
    spec = SurveySpec.from_dict({"name": "car_obj", "model": "single_track:SINGLE_TRACK",
                                 "speeds": {"start": 5.0, "stop": 60.0, "count": 8}})  # fmt: skip
    by_object = spec.replace(model=CAR)
    assert by_object.to_dict() == spec.to_dict() and model_path(CAR) == "single_track:SINGLE_TRACK"
    r = open_survey(run_survey(by_object, tmp_path / "o.h5", progress=False))
    assert r.designs["critical_speed"]["divergence"][0] == pytest.approx(42.45786, rel=1e-5)


@pytest.mark.parametrize(("path", "message"), [
    ("nowhere_module:MODEL", "cannot import 'nowhere_module'"),
    ("single_track:NOPE", "has no attribute 'NOPE'"),
    ("single_track:critical_speed", "is a function, not a jaxmoto.LinearModel"),
    ("kart", "unknown model 'kart'"),
])  # fmt: skip
def test_a_model_that_cannot_be_resolved_is_a_spec_error_naming_it(path, message):
    with pytest.raises(SpecError, match=message):
        SurveySpec.from_dict({"name": "x", "model": path, "speeds": {"start": 5.0, "stop": 60.0, "count": 8}})


def test_a_malformed_model_is_refused_when_defined():
    kw = {"name": "bad", "states": ("v", "r"), "descriptor": single_track.descriptor,
          "parameters": dict(CAR.parameters)}  # fmt: skip
    with pytest.raises(ValueError, match="domains"):
        jaxmoto.LinearModel(**kw, domains={"m": "sometimes"})
    with pytest.raises(ValueError, match=r"parameters\['m'\]"):
        jaxmoto.LinearModel(**{**kw, "parameters": {"m": 1500.0}})
    with pytest.raises(TypeError, match="extras"):  # the old bag of string keys: typed fields now
        jaxmoto.LinearModel(**kw, extras={"colour": "red"})
    with pytest.raises(
        ValueError, match=r"^bad: steady_state must be a jaxmoto.core.extensions.SteadyState, got dict$"
    ):
        jaxmoto.LinearModel(**kw, steady_state={"gains": {}})
    with pytest.raises(ValueError, match=r"^SteadyState: no output_units for 'r'$"):
        SteadyState(
            lambda p, U, c: {}, gains={"default": {"delta": ("r",)}}, input_units={"delta": "rad"}, output_units={}
        )
    with pytest.raises(ValueError, match=r"^bad: consistency.fields names unknown parameter\(s\) \['x'\]$"):
        jaxmoto.LinearModel(**kw, consistency=Consistency(lambda p, f: p, ("x",)))
    with pytest.raises(ValueError, match=r"^bad: speed_range must satisfy 0 < low < high, got \(5.0, 1.0\)$"):
        jaxmoto.LinearModel(**kw, speed_range=(5.0, 1.0))
    with pytest.raises(ValueError, match=r"^bad: give critical_speeds or per_design, not both$"):
        jaxmoto.LinearModel(
            **kw,
            critical_speeds={"a": jaxmoto.CriticalSpeed("default", "divergence")},
            per_design=PerDesign(lambda *a: {}, {"b": "b"}),
        )
    wrong = jaxmoto.LinearModel(**{**kw, "states": ("v", "r", "psi")})
    with pytest.raises(ValueError, match=r"must return \(3, 3\) matrices"):
        analysis.state_matrix(wrong, wrong.reference_values, 10.0)


def test_a_design_outside_its_domain_is_refused_at_the_single_point_api_and_coded_in_surveys():
    with pytest.raises(ValueError, match=r"m = -1.0 kg .*must be > 0"):
        analysis.eigenvalues(CAR, {**CAR.reference_values, "m": -1.0}, 10.0)
    codes = jax.vmap(CAR.validity)({k: jnp.full(3, v) for k, v in CAR.reference_values.items()} | {
        "m": jnp.array([1500.0, -1.0, jnp.nan])})  # fmt: skip
    assert codes.tolist() == [0, jaxmoto.Validity.OUTSIDE_DOMAIN, jaxmoto.Validity.NONFINITE]


@pytest.mark.parametrize("name", ["yeh_chen_1990", "whipple_meijaard_2007"])
def test_built_in_models_state_matrices_from_their_descriptor_equal_their_own_assembly(name):
    model = get_model(name)
    p = model.base_sets[model.default_base]()
    own = {"yeh_chen_1990": lambda U, c: jaxmoto.yeh_chen.equations.state_space_kernel(p, U, c)[0],
           "whipple_meijaard_2007": lambda U, c: jaxmoto.whipple.state_space_kernel(p, U)[0]}[name]  # fmt: skip
    for c in model.controls:
        for U in (0.7, 5.0, 23.0, 55.0):
            A = np.asarray(model.state_space(p, jnp.float64(U), c)[0])
            # Elimination vs the adjugate: both backward stable; entries reach ~1e3, so 1e-12 relative.
            np.testing.assert_allclose(A, own(jnp.float64(U), c), rtol=1e-11, atol=1e-12 * np.abs(A).max())


def test_the_docs_show_the_example_model_file_itself():
    # The page includes the file (literalinclude) rather than a copy that could drift from it.
    page = EXAMPLES.parent / "docs" / "tutorial" / "your-model.md"
    included = re.findall(r"```\{literalinclude\} (\S+)", page.read_text())
    assert [(page.parent / p).resolve() for p in included] == [(EXAMPLES / "single_track.py").resolve()]


def test_an_entry_zero_at_two_random_designs_but_not_a_third_is_refused_by_name():
    # x is drawn at 0.905, 0.763 and 1.204 around its reference 1.0 (core.structure's seeds): this
    # entry vanishes at the two designs the structural zeros are read off, and not at the third.
    def descriptor(p, control):
        return jnp.eye(1), {0: -jnp.eye(1), 1: jnp.where(p["x"] > 1.1, p["x"], 0.0) * jnp.eye(1)}

    model = jaxmoto.LinearModel(name="switch", parameters={"x": (1.0, "1", "a switch")}, states=("a",),
                                descriptor=descriptor)  # fmt: skip
    with pytest.raises(ValueError, match=r"^switch: descriptor entry A_1\[0, 0\] \('default'\) is zero at two random"):
        jaxmoto.critical_speeds(model, {"x": 1.0})


def test_the_model_comes_first_or_is_named_by_the_designs_type_in_every_spelling():
    bike = jaxmoto.whipple.meijaard_2007()
    W = jaxmoto.whipple.WHIPPLE
    want = jaxmoto.critical_speeds(W, bike)
    assert want["weave"] == pytest.approx(4.29238253634111, abs=1e-12)  # Meijaard et al. (2007), Table 2
    assert jaxmoto.critical_speeds(bike) == want
    assert jaxmoto.critical_speeds(bike, model=W) == want
    assert jaxmoto.critical_speeds(p=bike) == want
    assert jaxmoto.whipple.critical_speeds(bike) == want  # the model package's spelling: the same route
    with pytest.raises(TypeError, match=r"^cannot tell the model of a dict design: pass the model first"):
        jaxmoto.critical_speeds(dict(W.reference_values))
    # A copy of a built-in model does not take over its designs' type.
    import dataclasses

    dataclasses.replace(W, name="whipple_copy")
    assert jaxmoto.core.protocol.model_of(bike) is W
