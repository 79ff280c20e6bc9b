"""An optimum at the end of the speed range is recognised and reported (issue 21.4)."""

import dataclasses

from jaxmoto.optimization.bounds import speed_range_bound
from jaxmoto.optimization.result import Design, OptimizeResult
from jaxmoto.survey.spec import SurveySpec

SPEC = {"name": "edge", "model": "yeh_chen_1990", "speeds": {"start": 1.0, "stop": 40.0, "count": 40},
        "sampling": {"method": "sobol", "count": 16}, "parameters": {"t": {"min": 0.05, "max": 0.11}},
        "objective": {"quantity": "stable_width/free", "sense": "max"}}  # fmt: skip


def test_a_stable_interval_ending_at_stop_is_bounded_by_the_range_and_an_interior_one_is_not():
    spec = SurveySpec.from_dict(SPEC)
    at_stop = speed_range_bound(spec, "stable_width/free", 33.929, {"free": [[6.069, 39.998]]})
    assert "reaches the end of the speed range ([speeds] stop = 40 m/s)" in at_stop
    assert at_stop.endswith("widen [speeds] stop")
    assert speed_range_bound(spec, "stable_width/free", 2.328, {"free": [[6.069, 8.397]]}) == ""
    assert "widen [speeds] start" in speed_range_bound(spec, "critical_speed/fixed", 1.05, {})
    assert speed_range_bound(spec, "critical_speed/fixed", 20.0, {}) == ""
    assert speed_range_bound(spec, "distance_to_base", 0.3, {}) == ""


def test_the_result_reports_it_and_inspect_shows_it(tmp_path, capsys):
    from jaxmoto.cli import main
    from jaxmoto.optimization.store import write_result

    spec = SurveySpec.from_dict(SPEC)
    d = Design(values={"t": 0.1}, quantities={"stable_width/free": 33.929}, independent={"stable_width/free": 33.929},
               value=33.929, feasible=True, verified=True, stable_intervals={"free": [(6.069, 39.998)]})  # fmt: skip
    result = OptimizeResult(spec=spec, best={"t": 0.1}, value=33.929, independent_value=33.929, top=(d,),
                            history={k: [1.0] for k in ("value", "feasible_runs", "penalty", "learning_rate",
                                                         "seconds", "rejected_steps")},
                            starts={"t": [0.1]}, n_sampled=16, n_sampled_feasible=16, seconds={})  # fmt: skip
    assert "bounded by the speed range" in result.bounded_by
    assert dataclasses.replace(result, top=(dataclasses.replace(d, stable_intervals={"free": [(6.0, 30.0)]}),)
                               ).bounded_by == ""  # fmt: skip
    path = write_result(result, tmp_path / "edge.optimize.h5")
    assert main(["inspect", str(path)]) == 0
    assert "widen [speeds] stop" in capsys.readouterr().out
