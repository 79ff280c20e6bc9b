"""Survey engine: definitions, sampling, point-by-point agreement with the single-point API."""

import dataclasses
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import jaxmoto
from jaxmoto.core.analysis import validity
from jaxmoto.executors import LocalExecutor
from jaxmoto.outputs.reader import open_survey
from jaxmoto.survey.registry import MODELS
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.sampling import design_values
from jaxmoto.survey.spec import Axis, SpecError, Speeds, SurveySpec

SURVEYS = Path(__file__).resolve().parent.parent / "surveys"


@pytest.fixture(scope="module")
def grid_result(tmp_path_factory, grid_survey):
    spec = SurveySpec.from_dict(grid_survey())
    path = run_survey(spec, tmp_path_factory.mktemp("grid") / "g.h5", progress=False)
    return spec, open_survey(path)


def single_design(spec, r, i):
    values = {name: float(r.designs[name][i]) for name in spec.model_info.parameter_names}
    return jaxmoto.yeh_chen.Params(**values)


def test_grid_designs_are_the_cartesian_product_in_c_order(grid_result):
    spec, r = grid_result
    assert spec.n_designs == 12 and spec.n_chunks == 3
    np.testing.assert_array_equal(r.designs["t"], np.repeat([0.05, 0.08, 0.11], 4))
    np.testing.assert_array_equal(r.designs["m1"], np.tile(np.repeat([18.0, 26.0], 2), 3))
    np.testing.assert_array_equal(r.designs["Ixz"], np.tile([-20.0, -6.92], 6))
    # Fixed parameters are stored too; consistent ones recomputed per design.
    np.testing.assert_array_equal(r.designs["B"], 0.8)
    assert r.designs["Z1"][1] != r.designs["Z1"][2]  # m1 18 -> 26 kg moves the load forward


def test_invalid_designs_get_a_code_and_invalid_points_without_crashing(grid_result):
    _, r = grid_result
    bad = r.designs["Ixz"] == -20.0
    assert bad.sum() == 6
    assert np.all(r.designs["valid"][bad] == jaxmoto.Validity.INERTIA_NOT_POSITIVE_DEFINITE)
    assert np.all(r.designs["valid"][~bad] == 0)
    for c in ("fixed", "free"):
        assert np.all(r.points["class"][c][bad] == -1)
        assert np.all(np.isnan(r.points["max_real"][c][bad]))
    assert np.all(r.designs["strategy_case"][bad] == -1)
    assert all(np.all(np.isnan(v[bad])) for v in r.designs["critical_speed"].values())
    assert all(np.all(np.isnan(v[bad])) for v in r.designs["stable_width"].values())


def test_every_point_matches_the_single_point_api(grid_result):
    spec, r = grid_result
    speeds = r.points["speed"]
    lo, hi = spec.speeds.start, spec.speeds.stop
    for i in np.flatnonzero(r.designs["valid"] == 0):
        p = single_design(spec, r, i)
        for c in ("fixed", "free"):
            for j, U in enumerate(speeds):
                assert r.points["class"][c][i, j] == jaxmoto.classify(p, float(U), c)
                np.testing.assert_allclose(r.points["eigenvalues"][c][i, j], jaxmoto.eigenvalues(p, float(U), c),
                                           rtol=1e-10, atol=1e-10)  # fmt: skip
            g = jaxmoto.yeh_chen.steady_state(p, float(speeds[5]), c)
            for inp, outs in g.items():
                for name, v in outs.items():
                    assert r.points["gains"][c][inp][name][i, 5] == pytest.approx(float(v), rel=1e-10)
        crit = jaxmoto.critical_speeds(p, (lo, hi))
        for name, v in crit.items():
            got = r.designs["critical_speed"][name][i]
            # The survey brackets on its 3 m/s grid, the API on 0.05 m/s; both refine to ~1e-12.
            assert (math.isnan(v) and math.isnan(got)) or got == pytest.approx(v, abs=1e-9), name
        for c in ("fixed", "free"):
            want = jaxmoto.stable_intervals(p, c, (lo, hi))
            got = [tuple(x) for x in r.designs["stable_intervals"][c][i] if np.isfinite(x[0])]
            assert len(got) == len(want)
            np.testing.assert_allclose(got, want, atol=1e-9)
            # stable_width: the widest of the single-point API's intervals (intervals_between), 0 if none
            widest = max((b - a for a, b in want), default=0.0)
            assert r.designs["stable_width"][c][i] == pytest.approx(widest, abs=1e-9), c
        assert r.designs["strategy_case"][i] == int(
            getattr(jaxmoto.yeh_chen.StrategyCase, jaxmoto.yeh_chen.strategy_case(p).upper())
        )


@pytest.mark.parametrize("method", ["sobol", "lhs", "uniform"])
def test_designs_do_not_depend_on_the_chunk_size(method, grid_survey):
    d = grid_survey(sampling={"method": method, "count": 37, "seed": 3},
             parameters={"t": {"min": 0.05, "max": 0.11}, "m1": {"min": 15.0, "max": 30.0}})  # fmt: skip
    spec = SurveySpec.from_dict(d)
    whole = design_values(spec, 0, 37)
    parts = [design_values(spec, lo, min(37, lo + 5)) for lo in range(0, 37, 5)]
    for name in ("t", "m1"):
        np.testing.assert_array_equal(whole[name], np.concatenate([p[name] for p in parts]))
        assert whole[name].min() >= d["parameters"][name]["min"] and whole[name].max() <= d["parameters"][name]["max"]
    assert len(np.unique(whole["t"])) == 37


def test_sobol_chunks_in_any_order_are_a_fresh_scrambled_sobol_engines_points(grid_survey):
    # The engine is kept per process (drawing its scrambling costs more than a chunk's points):
    # chunks asked for out of order must still be scipy's points of a fresh engine, exactly.
    from scipy.stats import qmc

    d = grid_survey(sampling={"method": "sobol", "count": 64, "seed": 7},
             parameters={"t": {"min": 0.05, "max": 0.11}, "m1": {"min": 15.0, "max": 30.0}})  # fmt: skip
    spec = SurveySpec.from_dict(d)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(d=2, scramble=True, seed=7).random(64)
        other = qmc.Sobol(d=2, scramble=True, seed=8).random(64)
    spec8 = SurveySpec.from_dict(dict(d, sampling={"method": "sobol", "count": 64, "seed": 8}))
    for lo, hi in [(48, 64), (0, 16), (16, 48), (0, 64), (0, 1)]:
        got = design_values(spec, lo, hi)
        np.testing.assert_array_equal(got["t"], 0.05 + u[lo:hi, 0] * (0.11 - 0.05))
        np.testing.assert_array_equal(got["m1"], 15.0 + u[lo:hi, 1] * (30.0 - 15.0))
        # interleaved with another seed's chunks: each seed keeps its own engine
        np.testing.assert_array_equal(design_values(spec8, lo, hi)["t"], 0.05 + other[lo:hi, 0] * (0.11 - 0.05))


def test_lhs_puts_one_sample_in_each_stratum(grid_survey):
    d = grid_survey(sampling={"method": "lhs", "count": 20, "seed": 1},
             parameters={"t": {"min": 0.0 + 0.05, "max": 0.15}})  # fmt: skip
    t = design_values(SurveySpec.from_dict(d), 0, 20)["t"]
    np.testing.assert_array_equal(np.sort(np.floor((t - 0.05) / 0.005).astype(int)), np.arange(20))


BAD_SPECS = [
    ({"colour": "red"}, "unknown key 'colour'"),
    ({"speeds": {"start": 1.0, "stop": 40.0, "count": 10, "step": 1}}, "speeds.'step'|'step'"),
    ({"parameters": {"rake": {"min": 0.1, "max": 0.2, "count": 2}}}, "parameters.rake"),
    ({"parameters": {"t": {"min": 0.2, "max": 0.1, "count": 2}}}, "inverted range"),
    ({"parameters": {"t": {"values": []}}}, "parameters.t.values"),
    ({"parameters": {"t": {"min": 0.1, "max": 0.2}}}, "parameters.t.count"),
    ({"speeds": {"start": 0.0, "stop": 40.0, "count": 10}}, "speeds"),
    ({"speeds": {"start": 5.0, "stop": 4.0, "count": 10}}, "speeds"),
    ({"sampling": {"method": "halton"}}, "sampling.method"),
    ({"sampling": {"method": "sobol"}}, "sampling.count"),
    ({"overrides": {"m1": -3.0}}, "overrides"),
    ({"overrides": {"tyre": 1.0}}, "overrides.tyre"),
    ({"consistent": ["m2"]}, "consistent"),
    ({"model": "kart"}, "model"),
    ({"store": {"eigenvalues": "yes"}}, "store.eigenvalues"),
    ({"chunk": 0}, "chunk"),
    ({"parameters": {"t": {"min": 0.05, "max": 0.1, "count": 2, "width": 1}}}, "parameters.t.'width'|'width'"),
    # A range or list reaching outside a parameter's own domain, naming the key and the bound.
    ({"parameters": {"m1": {"min": -5.0, "max": 20.0, "count": 2}}}, r"parameters\.m1\.min = -5 .*m1 must be > 0"),
    ({"parameters": {"Cg1": {"min": -1.0, "max": 900.0, "count": 2}}}, r"parameters\.Cg1\.min .*must be >= 0"),
    ({"parameters": {"eps": {"values": [0.3, 2.0]}}}, r"parameters\.eps\.values\[1\] = 2 .*\(-pi/2, pi/2\)"),
    ({"parameters": {"Ca2": {"min": 0.0, "max": 1e4, "count": 2}}}, r"parameters\.Ca2\.min = 0 .*must be > 0"),
    # Missing keys and wrong types (msgspec's errors, in the dotted form of the key).
    ({"speeds": {"start": 1.0, "stop": 40.0}}, r"missing the required key speeds\.'count'"),
    ({"speeds": {"start": 1.0, "stop": 40.0, "count": "ten"}}, r"^speeds\.count must be an integer, got 'ten'$"),
    ({"speeds": {"start": True, "stop": 40.0, "count": 10}}, r"^speeds\.start must be a number, got True$"),
    ({"speeds": 40.0}, r"^speeds must be a table, got 40\.0$"),
    ({"sampling": {"method": "sobol", "count": 8, "seed": 1.5}}, r"^sampling\.seed must be an integer, got 1\.5$"),
    ({"name": 3}, r"^name must be a string, got 3$"),
    ({"base": ["weir_125cc"]}, r"^base must be a string, got \['weir_125cc'\]$"),
    ({"model": 3}, r"^model: a model is a name or a jaxmoto\.LinearModel, got int$"),
    ({"chunk": 2.5}, r"^chunk must be an integer, got 2\.5$"),
    ({"consistent": "H"}, r"^consistent must be an array, got 'H'$"),
    ({"store": {"gains": 1}}, r"^store\.gains must be true or false, got 1$"),
    ({"overrides": {"B": "soft"}}, r"^overrides\.B must be a number, got 'soft'$"),
    ({"parameters": {"t": 0.05}}, r"^parameters\.t must be a table, got 0\.05$"),
    (
        {"parameters": {"t": {"min": "low", "max": 0.1, "count": 2}}},
        r"^parameters\.t\.min must be a number, got 'low'$",
    ),
    ({"parameters": {"t": {"values": [0.05, "x"]}}}, r"^parameters\.t\.values\[1\] must be a number, got 'x'$"),
    ({"rerun": {"root_loci": [0, 0.5]}}, r"^rerun\.root_loci\[1\] must be an integer, got 0\.5$"),
]


@pytest.mark.parametrize(("change", "message"), BAD_SPECS)
def test_bad_specs_are_rejected_with_a_message_naming_the_key(change, message, grid_survey):
    with pytest.raises(SpecError, match=message) as err:
        SurveySpec.from_dict(grid_survey(**change))
    assert "\n" not in str(err.value) and "`" not in str(err.value) and "$" not in str(err.value)  # no msgspec paths


def test_a_missing_top_level_key_or_a_spec_that_is_not_a_table_is_named(grid_survey):
    with pytest.raises(SpecError, match=r"^survey spec is missing the required key 'name'$"):
        SurveySpec.from_dict({k: v for k, v in grid_survey().items() if k != "name"})
    with pytest.raises(SpecError, match=r"^survey spec must be a table, got \[1\]$"):
        SurveySpec.from_dict([1])


def test_keys_left_out_take_the_dataclass_defaults():
    minimal = {"name": "m", "model": "whipple_meijaard_2007", "speeds": {"start": 1.0, "stop": 2.0, "count": 2}}
    want = SurveySpec("m", "whipple_meijaard_2007", Speeds(1.0, 2.0, 2), base="meijaard_2007")
    assert SurveySpec.from_dict(minimal) == want
    axis = SurveySpec.from_dict({**minimal, "parameters": {"w": {"values": [1.0]}}}).parameters[0]
    assert axis == Axis("w", values=(1.0,))


def test_the_model_may_be_given_as_the_object():
    named = {"name": "m", "model": "whipple_meijaard_2007", "speeds": {"start": 1.0, "stop": 2.0, "count": 2}}
    spec = SurveySpec.from_dict({**named, "model": MODELS["whipple_meijaard_2007"]})
    assert spec.model is MODELS["whipple_meijaard_2007"]
    assert spec.to_json() == SurveySpec.from_dict(named).to_json()


@pytest.mark.parametrize("name", ["yeh_chen_1990", "whipple_meijaard_2007"])
def test_the_compiled_base_design_check_agrees_with_the_eager_rules(name):
    """validate() checks the base design with the compiled ``jaxmoto.validity`` (once per model, not
    ~600 eager dispatches); its codes must be the eager ones, valid and invalid designs alike."""
    model = MODELS[name]
    p = model.base_sets[model.default_base]()
    rng = np.random.default_rng(13)
    n = 64
    batch = {k: v * (1 + 0.6 * rng.uniform(-1, 1, n)) * np.where(rng.uniform(size=n) < 0.03, -1.0, 1.0)
             for k, v in model.as_dict(p).items()}  # fmt: skip
    batch[model.parameter_names[0]][5] = np.nan
    eager = np.asarray(model.validity(dataclasses.replace(p, **batch)))
    compiled = [int(validity(model, dataclasses.replace(p, **{k: v[i] for k, v in batch.items()})))
                for i in range(n)]  # fmt: skip
    np.testing.assert_array_equal(compiled, eager)
    assert len(set(eager)) >= 3  # valid, a domain code and a combination (or non-finite) code all occur


def test_spec_round_trips_through_its_stored_json(grid_result):
    spec, r = grid_result
    assert SurveySpec.from_dict(r.survey) == spec


# to_json() of the example surveys, as the code wrote it before the schema moved to msgspec: --resume
# compares the stored JSON byte for byte, so a change here makes existing files look like other surveys.
PINNED_JSON = {
    "sobol_design_space": (
        '{"name": "sobol_design_space", "model": "yeh_chen_1990", "base": "weir_125cc", "consistent": ["H", '
        '"j", "Z1", "c1"], "chunk": 256, "overrides": {"B": 1.0}, "speeds": {"start": 1.0, "stop": 40.0, '
        '"count": 128, "bracket_step": 0.25}, "sampling": {"method": "sobol", "count": 8192, "seed": 1990}, '
        '"parameters": {"eps": {"min": 0.3, "max": 0.65}, "t": {"min": 0.04, "max": 0.12}, "m1": {"min": '
        '15.0, "max": 30.0}, "k": {"min": 0.6, "max": 0.85}, "h1": {"min": 0.45, "max": 0.7}, "h2": {"min": '
        '0.55, "max": 0.8}, "Ca1": {"min": 8000.0, "max": 14000.0}, "Ca2": {"min": 9000.0, "max": 16000.0}, '
        '"Cg1": {"min": 400.0, "max": 900.0}, "Cg2": {"min": 700.0, "max": 1400.0}}, "store": '
        '{"eigenvalues": false, "max_real": true, "gains": false}, "rerun": {"root_loci": [0, 1, 2]}}'
    ),
    "rake_trail": (
        '{"name": "rake_trail", "model": "yeh_chen_1990", "base": "weir_125cc", "consistent": ["H", "j", '
        '"Z1", "c1"], "chunk": 256, "overrides": {}, "speeds": {"start": 1.0, "stop": 40.0, "count": 100, '
        '"bracket_step": 0.25}, "sampling": {"method": "grid", "seed": 0}, "parameters": {"eps": {"min": '
        '0.25, "max": 0.7, "count": 100}, "t": {"min": 0.02, "max": 0.14, "count": 100}}, "store": '
        '{"eigenvalues": false, "max_real": true, "gains": false}, "rerun": {"root_loci": [0, 5050, 9999], '
        '"map": ["eps", "t"]}}'
    ),
    # Integers where numbers are expected are stored as floats (1 -> 1.0), as they always were.
    "ints": (
        '{"name": "ints", "model": "whipple_meijaard_2007", "base": "meijaard_2007", "consistent": [], "chunk": '
        '256, "overrides": {}, "speeds": {"start": 1.0, "stop": 10.0, "count": 3, "bracket_step": 1.0}, '
        '"sampling": {"method": "grid", "seed": 0}, "parameters": {"mB": {"values": [80.0, 90.0]}, "w": {"min": '
        '1.0, "max": 2.0, "count": 2}}, "store": {"eigenvalues": false, "max_real": false, "gains": false}, '
        '"rerun": {"root_loci": [0]}}'
    ),
}
INTS = {"name": "ints", "model": "whipple_meijaard_2007",
        "speeds": {"start": 1, "stop": 10, "count": 3, "bracket_step": 1},
        "parameters": {"mB": {"values": [80, 90]}, "w": {"min": 1, "max": 2, "count": 2}}}  # fmt: skip


@pytest.mark.parametrize("name", PINNED_JSON)
def test_stored_json_of_the_example_surveys_is_unchanged(name):
    spec = SurveySpec.from_dict(INTS) if name == "ints" else SurveySpec.from_toml(SURVEYS / f"{name}.toml")
    assert spec.to_json() == PINNED_JSON[name]
    assert SurveySpec.from_dict(json.loads(spec.to_json())) == spec


def test_toml_spec_from_the_issue_loads(tmp_path):
    text = tmp_path / "rt.toml"
    text.write_text(
        'name = "rake_trail"\nmodel = "yeh_chen_1990"\nconsistent = ["H", "j", "Z1"]\n[overrides]\nB = 1.5\n'
        '[speeds]\nstart = 1.0\nstop = 40.0\ncount = 200\n[sampling]\nmethod = "sobol"\ncount = 4096\nseed = 7\n'
        "[parameters]\neps = { min = 0.35, max = 0.60 }\nt = { min = 0.04, max = 0.12 }\n"
        "m1 = { min = 15.0, max = 30.0 }\n"
        "[store]\neigenvalues = true\ngains = false\n"
    )
    spec = SurveySpec.from_toml(text)
    assert (spec.n_designs, spec.speeds.count, spec.varied) == (4096, 200, ("eps", "t", "m1"))


def test_whipple_survey_reproduces_the_benchmark_speeds(whipple_survey, tmp_path):
    spec = SurveySpec.from_dict(whipple_survey())
    r = open_survey(run_survey(spec, tmp_path / "w.h5", progress=False))
    assert r.designs["critical_speed"]["weave"][0] == pytest.approx(4.29238253634111, abs=1e-8)
    assert r.designs["critical_speed"]["capsize"][0] == pytest.approx(6.02426201538837, abs=1e-8)
    p = jaxmoto.whipple.meijaard_2007()
    for j, v in enumerate(r.points["speed"]):
        assert r.points["class"]["free"][0, j] == jaxmoto.whipple.classify(p, float(v))
    assert "strategy_case" not in r.designs


@pytest.mark.slow  # two spawned processes each import JAX and compile the kernel; the fast tier keeps
# test_store's pool run (LocalExecutor(workers=2) under Ctrl-C, resumed to the in-process result)
def test_two_worker_processes_give_identical_results(tmp_path, grid_result):
    spec, ref = grid_result
    r = open_survey(run_survey(spec, tmp_path / "w2.h5", executor=LocalExecutor(workers=2), progress=False))
    for c in ("fixed", "free"):
        np.testing.assert_array_equal(r.points["class"][c], ref.points["class"][c])
        np.testing.assert_array_equal(r.points["eigenvalues"][c], ref.points["eigenvalues"][c])
    for name, v in ref.designs["critical_speed"].items():
        np.testing.assert_array_equal(r.designs["critical_speed"][name], v)
