"""Inverse design (jaxmoto.optimize): it beats a brute-force survey, respects constraints and targets,
checks its optima by an independent route, rejects bad objectives, and the CLI prints paste-able TOML.

Every test optimises the Whipple bicycle over the same three parameters (trail c, steer-axis tilt
lam, front-frame mass centre xH) on the same coarse speed grid and batch of 16 runs, so that the
compiled quantity-and-Jacobian program is built once for the whole module.
"""

import copy
import dataclasses
import tomllib

import numpy as np
import numpy_whipple
import pytest

import jaxmoto
from jaxmoto.cli import main
from jaxmoto.optimization.kernels import batch_quantities
from jaxmoto.optimization.run import _Problem
from jaxmoto.optimization.store import read_result
from jaxmoto.survey.sampling import design_values
from jaxmoto.survey.spec import SpecError, SurveySpec

BOX = {"c": {"min": 0.04, "max": 0.12}, "lam": {"min": 0.2, "max": 0.5}, "xH": {"min": 0.8, "max": 1.0}}
BASE = {
    "name": "opt",
    "model": "whipple_meijaard_2007",
    "speeds": {"start": 0.5, "stop": 10.0, "count": 20, "bracket_step": 0.25},
    "sampling": {"method": "sobol", "count": 64, "seed": 1},  # not the survey's designs (seed 0, 16384)
    "parameters": BOX,
}
WEAVE_MIN = 4.5  # m/s: binds (the unconstrained optimum has its weave speed near 4.0 m/s)


def _spec(objective, **changes):
    d = copy.deepcopy(BASE) | {"objective": objective} | changes
    return SurveySpec.from_dict(d)


def _lapack_speeds(values):
    """Weave and capsize speeds of a design by the tests' own route (tests/numpy_whipple.py: the
    benchmark's canonical matrices in first-order form, NumPy (LAPACK) eigenvalues, brentq on the
    largest real part of the complex (weave) and real (capsize) eigenvalues), bracketed on a
    0.05 m/s grid: the first cell where the weave's goes negative, the capsize's positive."""
    p = jaxmoto.whipple.meijaard_2007(**values)
    A = numpy_whipple.whipple_A(p)
    grid = np.arange(0.5, 10.0001, 0.05)
    brackets = {}
    for name, cplx, sign in (("weave", True, -1), ("capsize", False, +1)):
        f = np.array([numpy_whipple.largest_real_part(A, U, cplx) for U in grid])
        i = int(np.flatnonzero(np.sign(f[1:]) * sign > np.sign(f[:-1]) * sign)[0])
        brackets[name] = (grid[i], grid[i + 1])
    return numpy_whipple.weave_and_capsize(p, brackets, xtol=1e-13, rtol=4 * np.finfo(float).eps)


@pytest.fixture(scope="module")
def constrained():
    weave = f"critical_speed/weave >= {WEAVE_MIN}"
    spec = _spec({"quantity": "stable_width/free", "sense": "max", "constraints": [weave], "iterations": 100})
    return spec, jaxmoto.optimize(spec)


@pytest.mark.slow  # 1,024 batches of the quantity program; the fast tier keeps the optimum's independent check
def test_the_optimiser_beats_a_sobol_survey_of_16384_designs_with_the_same_bounds(constrained):
    spec, result = constrained
    # The survey: 16384 Sobol designs (seed 0) of the same box, each evaluated by the survey kernel's
    # per-design quantities (the same batch program, so no second compilation).
    survey = spec.replace(sampling=spec.sampling.__class__("sobol", 16384, 0), objective=None)
    problem = _Problem(spec)
    values = design_values(survey, 0, survey.n_designs)
    u = np.stack([(values[n] - problem.lo[i]) / (problem.hi[i] - problem.lo[i]) for i, n in enumerate(spec.varied)], 1)
    width, weave = [], []
    for lo in range(0, len(u), 16):
        q, _ = batch_quantities(u[lo : lo + 16], problem.lo, problem.hi, problem.base_jnp, problem.speeds,
                                model=problem.model, varied=spec.varied,
                                consistent_fields=())  # fmt: skip
        width.append(np.asarray(q["stable_width/free"]))
        weave.append(np.asarray(q["critical_speed/weave"]))
    width, weave = np.concatenate(width), np.concatenate(weave)
    survey_best = np.max(width[weave >= WEAVE_MIN])
    assert result.value >= survey_best
    assert result.history["value"][-1] == result.value
    assert np.all(np.diff(result.history["value"]) >= 0)  # the best so far never gets worse
    print(f"optimiser {result.value:.9f} m/s vs survey best {survey_best:.9f} m/s")


def test_the_constraint_holds_by_an_independent_route_and_the_result_is_verified(constrained):
    _, result = constrained
    best = result.top[0]
    assert best.verified and best.values == result.best
    ref = _lapack_speeds(result.best)
    # brentq to 1e-13 m/s on LAPACK eigenvalues against the kernel's regula falsi to ~1e-13 m/s:
    # 1e-6 m/s is the optimiser's own agreement tolerance.
    assert ref["weave"] >= WEAVE_MIN - 1e-6
    assert ref["capsize"] - ref["weave"] == pytest.approx(result.value, abs=1e-6)
    assert result.independent_value == pytest.approx(result.value, abs=result.tolerance)
    for d in result.top:
        assert d.independent["critical_speed/weave"] >= WEAVE_MIN - result.tolerance
    # The constraint binds: the optimum sits on it (the exact-penalty runs end within 1e-3 m/s).
    assert best.quantities["critical_speed/weave"] - WEAVE_MIN < 1e-3


def test_target_mode_reaches_the_target_speed():
    spec = _spec({"quantity": "critical_speed/capsize", "target": 6.5, "iterations": 80})
    result = jaxmoto.optimize(spec)
    assert result.value == pytest.approx(6.5, abs=1e-6)
    assert _lapack_speeds(result.best)["capsize"] == pytest.approx(6.5, abs=2e-6)
    assert all(np.isfinite(result.history["value"]))


@pytest.mark.parametrize(
    "objective, match",
    [
        ({"sense": "max"}, r"missing the required key objective\.'quantity'"),
        ({"quantity": "stable_width/fixed", "sense": "max"}, r"objective\.quantity: 'stable_width/fixed' is not a "),
        ({"quantity": "stable_width/free"}, r"objective: give exactly one of sense"),
        ({"quantity": "stable_width/free", "sense": "max", "target": 2.0}, r"objective: give exactly one of sense"),
        ({"quantity": "stable_width/free", "sense": "up"}, r"objective\.sense: expected"),
        ({"quantity": "stable_width/free", "sense": "max", "constraints": ["critical_speed/weave > 4"]},
         r"objective\.constraints\[0\] = 'critical_speed/weave > 4': expected"),
        ({"quantity": "stable_width/free", "sense": "max", "constraints": ["critical_speed/weave >= 4", 5]},
         r"objective\.constraints\[1\] must be a string"),
        ({"quantity": "stable_width/free", "sense": "max", "constraints": ["critical_speed/wobble <= 4"]},
         r"objective\.constraints\[0\]: 'critical_speed/wobble' is not a quantity"),
        ({"quantity": "stable_width/free", "sense": "max", "starts": 0}, r"objective\.starts must be an integer >= 1"),
        ({"quantity": "stable_width/free", "sense": "max", "learning_rate": 2.0}, r"objective\.learning_rate must"),
        ({"quantity": "stable_width/free", "sense": "max", "step": 2.0}, r"unknown key objective\.'step'"),
    ],
)  # fmt: skip
def test_a_bad_objective_is_a_spec_error_naming_the_key(objective, match):
    with pytest.raises(SpecError, match=match):
        _spec(objective)


def test_an_axis_of_values_cannot_be_optimised_and_a_spec_without_objective_is_refused():
    grid = copy.deepcopy(BASE) | {"sampling": {"method": "grid"}}
    grid["parameters"] = {"c": {"values": [0.05, 0.08]}}
    with pytest.raises(SpecError, match=r"parameters\.c: lists values; the optimiser needs a range"):
        SurveySpec.from_dict(grid | {"objective": {"quantity": "stable_width/free", "sense": "max"}})
    with pytest.raises(SpecError, match=r"objective: the spec has no \[objective\] table"):
        jaxmoto.optimize(SurveySpec.from_dict(copy.deepcopy(BASE)))


def test_the_objective_round_trips_through_the_spec_json():
    both = "critical_speed/weave <= critical_speed/capsize"
    spec = _spec({"quantity": "stable_width/free", "sense": "min", "constraints": [both]})
    import json

    assert SurveySpec.from_dict(json.loads(spec.to_json())) == spec


def test_the_cli_writes_the_file_and_prints_overrides_a_spec_accepts(tmp_path, capsys):
    text = """name = "cli_opt"
model = "whipple_meijaard_2007"
[overrides]
mH = 4.0
[speeds]
start = 0.5
stop = 10.0
count = 20
bracket_step = 0.25
[sampling]
method = "sobol"
count = 32
seed = 3
[parameters]
c = { min = 0.04, max = 0.12 }
lam = { min = 0.2, max = 0.5 }
xH = { min = 0.8, max = 1.0 }
[objective]
quantity = "critical_speed/weave"
sense = "min"
constraints = ["stable_width/free >= 1.5"]
iterations = 40
top = 4
"""
    path = tmp_path / "opt.toml"
    path.write_text(text)
    out = tmp_path / "opt.h5"
    assert main(["optimize", str(path), "--out", str(out), "--no-progress", "--rerun", "save"]) == 0
    printed = capsys.readouterr().out
    pasted = tomllib.loads(printed)["overrides"]
    assert set(pasted) == {"mH", "c", "lam", "xH"} and pasted["mH"] == 4.0
    # Paste it: the spec with the varied parameters fixed at the optimum.
    d = tomllib.loads(text)
    d.pop("parameters"), d.pop("objective")
    d["overrides"], d["sampling"] = pasted, {"method": "grid"}
    fixed = SurveySpec.from_dict(d)
    f = read_result(out)
    assert f["attrs"]["file_kind"] == "optimisation" and f["attrs"]["schema_version"] == 1
    best = {k: v for k, v in fixed.overrides if k in ("c", "lam", "xH")}
    assert best == {k: f[f"top/{k}"][0] for k in best}
    assert f["top/verified"][0] == 1 and f["top/kernel/stable_width/free"][0] >= 1.5
    assert len(f["history/value"]) == 41 and f["attrs"]["value"] == f["history/value"][-1]
    assert out.with_suffix(".rrd").stat().st_size > 0
    # An existing file is refused (exit 2, one line) unless --overwrite.
    assert main(["optimize", str(path), "--out", str(out), "--no-progress"]) == 2
    assert "exists" in capsys.readouterr().err


def test_steps_into_designs_without_the_quantity_are_taken_back_and_never_reported():
    """With the speed range starting at 4.5 m/s, the weave speed leaves it (NaN) inside the box (the
    constraint weave >= 4.5 m/s binds in the tests above): the runs
    minimising it step over the edge, are taken back, and end on the feasible side; same grid shapes
    as the other tests (38 bracketing cells), so the compiled program is shared."""
    spec = _spec({"quantity": "critical_speed/weave", "sense": "min", "iterations": 60},
                 speeds={"start": 4.5, "stop": 14.0, "count": 20, "bracket_step": 0.25})  # fmt: skip
    result = jaxmoto.optimize(spec)
    assert result.history["rejected_steps"].sum() > 0
    assert np.all(np.isfinite(result.history["value"]))
    best = next(d for d in result.top if d.verified)
    assert best.values == result.best and 4.5 <= result.value < 4.6
    # Runs that end with the weave speed on the range's first speed itself (within round-off) are
    # refused, not reported: there the kernel sees the boundary and LAPACK does not (NaN).
    for d in result.top:
        assert d.verified or "independent route nan" in d.note
    assert _lapack_speeds(result.best)["weave"] == pytest.approx(result.value, abs=1e-6)


def test_an_optimum_the_independent_route_contradicts_is_refused(monkeypatch, constrained):
    import jaxmoto.optimization.run as run

    real = run.independent_quantities

    def shifted(model, p, grid):
        q = real(model, p, grid)
        return q | {"stable_width/free": q["stable_width/free"] + 1e-3}  # beyond the 1e-6 m/s tolerance

    monkeypatch.setattr(run, "independent_quantities", shifted)
    spec, _ = constrained
    with pytest.raises(run.OptimizeError, match=r"independent route does not confirm .* stable_width/free: kernel"):
        jaxmoto.optimize(spec.replace(objective=dataclasses.replace(spec.objective, iterations=5, top=2)))


class _Recorder:
    """A progress reporter and a sink at once, recording what a run calls (:mod:`jaxmoto.survey.progress`,
    :mod:`jaxmoto.outputs.sinks`)."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        if name in ("begin", "advance", "describe", "say", "end", "start", "log_chunk", "log_iteration", "finish",
                    "close"):  # fmt: skip
            return lambda *args, **kw: self.calls.append((name, args, kw))
        raise AttributeError(name)

    def names(self):
        return [c[0] for c in self.calls]


def test_the_survey_and_the_optimiser_report_through_one_reporter_and_one_sink_protocol(tmp_path):
    reporter = _Recorder()
    survey_sink, optimise_sink = _Recorder(), _Recorder()
    grid = copy.deepcopy(BASE) | {"sampling": {"method": "grid"}, "chunk": 4}
    grid["parameters"] = {"c": {"min": 0.04, "max": 0.12, "count": 3}, "lam": {"values": [0.2, 0.5]}}
    survey = SurveySpec.from_dict(grid)
    out = jaxmoto.run_survey(survey, tmp_path / "s.h5", progress=reporter, stream=survey_sink)
    n_survey = len(reporter.calls)
    spec = _spec({"quantity": "stable_width/free", "sense": "max", "iterations": 3, "top": 2})
    result = jaxmoto.optimize(spec, tmp_path / "o.h5", progress=reporter, stream=optimise_sink)
    # One reporter object, reused: a bar over the survey's points, then one over the evaluations.
    s, o = reporter.calls[:n_survey], reporter.calls[n_survey:]
    assert s[0][0] == "begin" and s[0][1] == (survey.n_points,) and s[0][2]["unit"] == "pt"
    assert sum(c[1][0] for c in s if c[0] == "advance") == survey.n_points and s[-1][0] == "end"
    assert o[0][0] == "begin" and o[0][1] == (4,) and o[0][2]["unit"] == "it"
    assert [c[0] for c in o].count("advance") == 4 and o[-1][0] == "end"
    # The same sink protocol: start(spec, out), the run's own events, finish(result), close().
    assert survey_sink.calls[0][:2] == ("start", (survey, out)) and survey_sink.names()[-2:] == ["finish", "close"]
    assert set(survey_sink.names()[1:-2]) == {"log_chunk"} and survey_sink.calls[-2][1] == (out,)
    assert optimise_sink.calls[0][:2] == ("start", (spec, tmp_path / "o.h5"))
    assert optimise_sink.names()[1:-2] == ["log_iteration"] * 4 and optimise_sink.calls[-2][1] == (result,)
    # ... and the optimiser's HDF5 file is a sink beside it: written at finish, refused if it exists.
    assert read_result(tmp_path / "o.h5")["attrs"]["value"] == result.value
    with pytest.raises(FileExistsError, match=r"o\.h5 exists: pass --overwrite"):
        jaxmoto.optimize(spec, tmp_path / "o.h5", stream=optimise_sink)
