"""Per-design quantities in surveys: ``/designs/stable_width/<control>`` and the ``[store] gradients``
``/designs/gradient/<quantity>/<parameter>``, against the single-point API (an independent code
path: boundaries listed, then ``intervals_between`` with ``classify``) and central differences of
it; a resumed file with gradients is identical to an uninterrupted one."""

import math

import h5py
import jax
import numpy as np
import pytest
from survey_files import assert_same, read_all

import jaxmoto
from jaxmoto.outputs.reader import open_survey
from jaxmoto.outputs.schema import layout
from jaxmoto.outputs.space import final_bytes, staged_bytes
from jaxmoto.outputs.summary import summarise
from jaxmoto.survey.quantities import quantity_names
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SpecError, Store, SurveySpec
from jaxmoto.yeh_chen.model import YEH_CHEN

QUANTITIES = list(quantity_names(YEH_CHEN))
SPEEDS = (1.0, 40.0)
# A grid of 16 designs in 4 chunks: t = 0.02 m with B = 10 N m s/rad leaves free control stable
# nowhere in 1-40 m/s (stable width 0), with B = 0.8 stable over 0.27 m/s only (bracketed on 0.05
# m/s so that the survey resolves it: crossings closer than the bracket spacing are not);
# Ixz = -20 kg m^2 makes the inertia tensor indefinite (invalid designs: NaN quantities and
# gradients); m2 moves U_c, so fixed control has nonzero gradients too (U_c does not depend on t,
# B or Ixz: those are exactly 0).
SPEC = {
    "name": "grads",
    "model": "yeh_chen_1990",
    "consistent": ["H", "j", "Z1"],
    "chunk": 4,
    "speeds": {"start": SPEEDS[0], "stop": SPEEDS[1], "count": 8, "bracket_step": 0.05},
    "sampling": {"method": "grid"},
    "parameters": {
        "t": {"values": [0.02, 0.09]},
        "B": {"values": [0.8, 10.0]},
        "m2": {"values": [150.0, 170.0]},
        "Ixz": {"values": [-20.0, -6.92]},
    },
    "store": {"gradients": QUANTITIES},
}

# Central differences with a relative step h = 1e-5 (as tests/test_sensitivity.py): the truncation
# error is ~h^2 q'''/q' (1e-10 relative for derivatives varying on the scale of the parameter) and
# the rounding error ~ (root error ~1e-13 m/s: closed forms and regula falsi) / (2 h), ~5e-9 m/s
# in units of p dq/dp; so rel 1e-6 (the bar) and abs 1e-7 m/s on p dq/dp (for the
# derivatives that are exactly 0) leave a margin of 20 or more over both.
FD_STEP = 1e-5
FD_RTOL = 1e-6
FD_ATOL = 1e-7

# The consistency map the survey applies, compiled once (eagerly it is hundreds of small dispatches).
_consistent = jax.jit(lambda p: YEH_CHEN.make_consistent(p, ("H", "j", "Z1")))


def api_quantities(p) -> dict:
    """The per-design quantities of one design by the single-point API (not the survey kernel)."""
    out = {f"critical_speed/{k}": v for k, v in jaxmoto.critical_speeds(p, SPEEDS).items()}
    for c in ("fixed", "free"):
        out[f"stable_width/{c}"] = max((b - a for a, b in jaxmoto.stable_intervals(p, c, SPEEDS)), default=0.0)
    return out


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    spec = SurveySpec.from_dict(SPEC)
    path = run_survey(spec, tmp_path_factory.mktemp("grads") / "g.h5", progress=False)
    return spec, path, open_survey(path)


def design_at(spec, r, i, **change):
    """Design ``i`` of the survey (its varied values, ``change`` applied) through the survey's own map:
    base design, varied values, consistent fields."""
    values = {n: float(r.designs[n][i]) for n in spec.varied} | change
    return _consistent(jax.tree_util.tree_map(np.float64, spec.base_params().replace(**values)))


def test_stable_width_is_the_widest_interval_of_the_single_point_api_and_0_where_none(survey):
    spec, _, r = survey
    valid = np.flatnonzero(r.designs["valid"] == 0)
    assert valid.size == 8 and np.all(r.designs["valid"][r.designs["Ixz"] == -20.0] != 0)
    none = 0
    for i in valid:
        p = design_at(spec, r, i)
        for c in ("fixed", "free"):
            intervals = jaxmoto.stable_intervals(p, c, SPEEDS)
            want = max((b - a for a, b in intervals), default=0.0)
            # Both bracket on 0.05 m/s grids and refine the boundaries to ~1e-12 m/s.
            assert r.designs["stable_width"][c][i] == pytest.approx(want, abs=1e-9), (i, c)
            none += not intervals
    assert none == 2  # free control at t = 0.02 m, B = 10 N m s/rad (both m2): stored as exactly 0
    assert np.sum(r.designs["stable_width"]["free"][valid] == 0.0) == 2
    for c in ("fixed", "free"):
        assert np.all(np.isnan(r.designs["stable_width"][c][r.designs["valid"] != 0]))
    s = summarise(survey[1], r)  # inspect: over valid computed designs; the base design's widths too
    assert s["stable_widths"]["free"]["stable_somewhere"] == "6/8" and s["stable_widths"]["free"]["min"] == 0.0
    base = jaxmoto.stable_intervals(spec.base_params(), "free", SPEEDS)
    assert s["base"]["stable_width"]["free"] == pytest.approx(max(b - a for a, b in base), abs=1e-9)


def test_stored_gradients_match_central_differences_of_the_single_point_api(survey):
    spec, _, r = survey
    g = r.designs["gradient"]
    # The valid designs with m2 = 170 kg: every (t, B) pair, the stable-nowhere one included (the
    # other four differ in m2 only; the single-point API's calls are what this test spends).
    for i in np.flatnonzero((r.designs["valid"] == 0) & (r.designs["m2"] == 170.0)):
        here = api_quantities(design_at(spec, r, i))
        for name in spec.varied:
            v = float(r.designs[name][i])
            h = FD_STEP * abs(v)
            up = api_quantities(design_at(spec, r, i, **{name: v + h}))
            down = api_quantities(design_at(spec, r, i, **{name: v - h}))
            for q in QUANTITIES:
                got = float(g[q.split("/")[0]][q.split("/")[1]][name][i])
                if math.isnan(here[q]):
                    assert math.isnan(got), (i, q, name)
                    continue
                fd = (up[q] - down[q]) / (2 * h)
                assert got * v == pytest.approx(fd * v, rel=FD_RTOL, abs=FD_ATOL), (i, q, name, got, fd)


def test_gradients_are_nan_exactly_where_the_quantity_is(survey):
    _, _, r = survey
    for group, by_key in r.designs["gradient"].items():
        for key, by_param in by_key.items():
            q = r.designs[group][key]
            for name, d in by_param.items():
                np.testing.assert_array_equal(np.isnan(d), np.isnan(q), err_msg=f"{group}/{key} by {name}")
    bad = r.designs["valid"] != 0
    assert all(np.all(np.isnan(d[bad])) for k in r.designs["gradient"]["stable_width"].values() for d in k.values())


def test_gradient_datasets_follow_the_schema_with_units_per_unit_of_the_parameter(survey):
    spec, path, _ = survey
    with h5py.File(path, "r") as f:
        for d in layout(spec, spec.model_info):
            assert f[d.path].shape == d.shape and f[d.path].dtype == np.dtype(d.dtype), d.path
        units = {n: f[f"designs/gradient/stable_width/free/{n}"].attrs["units"] for n in spec.varied}
        meaning = f["designs/gradient/critical_speed/fixed/t"].attrs["meaning"]
    assert units == {"t": "m/s/m", "B": "m/s/(N m s/rad)", "m2": "m/s/kg", "Ixz": "m/s/(kg m^2)"}
    assert "total derivative through the consistent fields H, j, Z1" in meaning
    # Only varied parameters are differentiated: a fixed one (a) has no dataset.
    assert sorted(open_survey(path).designs["gradient"]["critical_speed"]["fixed"]) == sorted(spec.varied)


def test_a_resumed_survey_with_gradients_is_identical_to_an_uninterrupted_one(survey, tmp_path):
    spec, path, _ = survey
    out = tmp_path / "resumed.h5"

    def stop(k):
        raise RuntimeError("stop after one chunk")

    with pytest.raises(RuntimeError, match="stop after one chunk"):
        run_survey(spec, out, progress=False, on_chunk=stop)
    with h5py.File(out, "r") as f:
        assert f.attrs["stage"] == "running" and f["chunks/complete"][()].sum() == 1
    run_survey(spec, out, resume=True, progress=False)
    assert_same(read_all(out), read_all(path))


def test_the_disk_check_counts_the_gradient_datasets():
    spec = SurveySpec.from_dict(SPEC)
    plain = spec.replace(store=Store())
    n = len(QUANTITIES) * len(spec.varied)  # (D,) float64 each
    assert staged_bytes(spec, spec.model_info) - staged_bytes(plain, plain.model_info) >= 8 * spec.n_designs * n
    assert final_bytes(spec, spec.model_info) - final_bytes(plain, plain.model_info) >= 8 * spec.n_designs * n


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"store": {"gradients": ["critical_speed/nope"]}}, r"^store\.gradients = 'critical_speed/nope' is not"),
        ({"store": {"gradients": ["stable_width/free", "stable_width/free"]}}, r"^store\.gradients: .* given twice"),
        ({"store": {"gradients": "critical_speed/fixed"}}, r"^store\.gradients must be an array"),
        ({"parameters": {}, "sampling": {"method": "grid"}}, r"^store\.gradients: the survey varies no parameter"),
        ({"model": "whipple_meijaard_2007", "consistent": [], "parameters": {"c": {"values": [0.08]}},
          "store": {"gradients": ["stable_width/fixed"]}}, r"store\.gradients = 'stable_width/fixed'.*weave"),
    ],
)  # fmt: skip
def test_a_bad_gradients_list_is_a_spec_error_naming_store_gradients(change, match):
    with pytest.raises(SpecError, match=match):
        SurveySpec.from_dict({**SPEC, **change})


def test_gradients_round_trip_and_leave_the_json_of_other_specs_alone():
    spec = SurveySpec.from_dict(SPEC)
    assert spec.store.gradients == tuple(QUANTITIES)
    assert SurveySpec.from_dict(spec.to_dict()) == spec
    assert "gradients" not in spec.replace(store=Store()).to_json()  # --resume compares it byte for byte
    assert Store(gradients=["stable_width/free"]).gradients == ("stable_width/free",)
