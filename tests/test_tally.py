"""The tally layer of the rerun stream (jaxmoto.outputs.tally), tested without rerun.

What the stream shows is what a :class:`SurveyTally` adds up: the tallies of chunks in any order,
or of a resumed run completed from the finished file, equal those of one in-order pass, and
those equal what the HDF5 file holds.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from jaxmoto.outputs import tally as tally_module
from jaxmoto.outputs.reader import open_survey
from jaxmoto.outputs.schema import CLASS_UNSET
from jaxmoto.outputs.tally import HISTOGRAM_BINS, SurveyTally, map_axes
from jaxmoto.survey.kernel import compute_chunk
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SurveySpec

ROOT_LOCI = [0, 5, 13]


@pytest.fixture(scope="module")
def make_spec(stream_survey):
    """``make_spec(**changes) -> SurveySpec``: test_stream's survey (conftest) with ROOT_LOCI."""
    return lambda **changes: SurveySpec.from_dict({**stream_survey(name="tally_grid", rerun={"root_loci": ROOT_LOCI}),
                                                   **changes})  # fmt: skip


@pytest.fixture(scope="module")
def survey(make_spec, tmp_path_factory):
    spec = make_spec()
    out = run_survey(spec, tmp_path_factory.mktemp("tally") / "s.h5", progress=False)
    chunks = [compute_chunk(spec, k)[0] for k in range(spec.n_chunks)]
    return spec, out, chunks


def _tally(spec, chunks, order, *, fill=None):
    t = SurveyTally(spec)
    loci = []
    for done, k in enumerate(order, start=1):
        loci += t.add_chunk(k, chunks[k], done=done + spec.n_chunks - len(order), elapsed=0.5 * done)
    if fill is not None:
        loci += t.fill_from_file(fill)
    return t, {locus.design: locus for locus in loci}


def _same(a: SurveyTally, b: SurveyTally):
    for name in a.counts:
        np.testing.assert_array_equal(a.counts[name], b.counts[name])
    assert a.maps.keys() == b.maps.keys()
    for c in a.maps:
        np.testing.assert_array_equal(a.maps[c], b.maps[c])


def test_one_in_order_pass_tallies_what_the_file_holds(survey):
    spec, out, chunks = survey
    t, loci = _tally(spec, chunks, range(spec.n_chunks))
    res = open_survey(out)
    edges = np.linspace(spec.speeds.start, spec.speeds.stop, HISTOGRAM_BINS + 1)
    np.testing.assert_allclose(t.edges, edges)
    assert sum(int(c.sum()) for c in t.counts.values()) > 0
    for name, v in res.designs["critical_speed"].items():
        assert t.counts[name].sum() == np.isfinite(v).sum()
        np.testing.assert_array_equal(t.counts[name], np.histogram(v[np.isfinite(v)], bins=edges)[0])
    # Grid map: column = eps index, row = n_t - 1 - t index (t upwards), one slice per speed.
    n_eps, n_t = spec.grid_shape
    for c in ("fixed", "free"):
        m = t.maps[c]
        assert m.shape == (n_t, n_eps, spec.speeds.count) and (m != CLASS_UNSET).all()
        for ie, it in [(0, 0), (3, 0), (0, 3), (2, 1)]:
            i = np.ravel_multi_index((ie, it), spec.grid_shape)
            np.testing.assert_array_equal(m[n_t - 1 - it, ie], res.points["class"][c][i])
    assert sorted(loci) == ROOT_LOCI
    for i, locus in loci.items():
        assert locus.valid == 0
        for c in ("fixed", "free"):
            np.testing.assert_array_equal(locus.eigenvalues[c], res.points["eigenvalues"][c][i])
    assert t.complete and t.points_done == spec.n_points == t.points_run
    assert t.points_per_second == pytest.approx(spec.n_points / (0.5 * spec.n_chunks))


def test_chunks_out_of_order_give_the_same_tallies_as_one_in_order_pass(survey):
    spec, _, chunks = survey
    ref, ref_loci = _tally(spec, chunks, range(spec.n_chunks))
    for order in ([3, 2, 1, 0], [2, 0, 3, 1]):
        t, loci = _tally(spec, chunks, order)
        _same(t, ref)
        assert loci.keys() == ref_loci.keys()
        for i in loci:
            np.testing.assert_array_equal(loci[i].eigenvalues["free"], ref_loci[i].eigenvalues["free"])
        # The root-locus axes drawn with the last locus cover every locus, whatever the order.
        assert list(loci.values())[-1].extent == list(ref_loci.values())[-1].extent
    x0, x1, y = list(ref_loci.values())[-1].extent["free"]
    lam = np.stack([locus.eigenvalues["free"] for locus in ref_loci.values()])
    assert x0 == pytest.approx(1.05 * lam.real.min()) and x1 == pytest.approx(1.05 * max(lam.real.max(), 1.0))
    assert y == pytest.approx(1.05 * max(np.abs(lam.imag).max(), 1.0))


def test_a_resumed_run_filled_from_the_finished_file_gives_the_same_tallies(survey):
    spec, out, chunks = survey
    ref, ref_loci = _tally(spec, chunks, range(spec.n_chunks))
    t, loci = _tally(spec, chunks, [2, 3], fill=out)  # chunks 0 and 1 ran before the interruption
    _same(t, ref)
    assert sorted(loci) == ROOT_LOCI  # 0 and 5 from the file, 13 from chunk 3
    for i in ROOT_LOCI:
        np.testing.assert_array_equal(loci[i].eigenvalues["fixed"], ref_loci[i].eigenvalues["fixed"])
    # Progress counts the earlier run's chunks as done, the throughput only this run's points.
    assert t.points_done == spec.n_points and t.points_run == 2 * spec.chunk * spec.speeds.count


def test_an_incomplete_or_missing_file_changes_nothing(survey, tmp_path):
    spec, out, chunks = survey
    t, _ = _tally(spec, chunks, [1])
    before = {c: m.copy() for c, m in t.maps.items()}
    assert t.fill_from_file(tmp_path / "missing.h5") is None
    running = tmp_path / "running.h5"
    running.write_bytes(out.read_bytes())
    with h5py.File(running, "a") as f:
        f.attrs["stage"] = "running"
    assert t.fill_from_file(running) is None
    for c in before:
        np.testing.assert_array_equal(t.maps[c], before[c])
    assert (t.maps["free"] == CLASS_UNSET).any() and not t.complete


@pytest.mark.slow  # a third varied parameter: a kernel of its own (~20 s to compile) for one mapping rule
def test_a_grid_map_shows_further_parameters_at_their_first_value(make_spec):
    spec = make_spec(
        parameters={
            "eps": {"min": 0.35, "max": 0.60, "count": 2},
            "m1": {"min": 15.0, "max": 30.0, "count": 2},
            "t": {"min": 0.04, "max": 0.12, "count": 3},
        },
        rerun={"map": ["t", "eps"], "root_loci": []},
    )
    assert map_axes(spec) == ("t", "eps")
    t = SurveyTally(spec)
    rows = [compute_chunk(spec, k)[0] for k in range(spec.n_chunks)]
    for k, r in enumerate(rows):
        t.add_chunk(k, r, done=k + 1, elapsed=1.0)
    cls = np.concatenate([r["points/class/free"] for r in rows])
    for it in range(3):
        for ie in range(2):
            i = np.ravel_multi_index((ie, 0, it), spec.grid_shape)  # m1 at its first value
            np.testing.assert_array_equal(t.maps["free"][1 - ie, it], cls[i])


def test_a_sampled_map_keeps_the_first_designs_in_the_unit_square(make_spec, monkeypatch):
    monkeypatch.setattr(tally_module, "MAX_SCATTER", 6)
    spec = make_spec(
        sampling={"method": "sobol", "count": 8, "seed": 3},
        parameters={"eps": {"min": 0.35, "max": 0.60}, "t": {"min": 0.04, "max": 0.12}},
        rerun={"root_loci": [0]},
    )
    t = SurveyTally(spec)
    rows = [compute_chunk(spec, k)[0] for k in range(spec.n_chunks)]
    t.add_chunk(1, rows[1], done=1, elapsed=1.0)  # designs 4..7: only 4 and 5 are mapped
    pos, have = t.scatter_points()
    assert have.tolist() == [False] * 4 + [True] * 2
    eps, tt = rows[1]["designs/eps"][:2], rows[1]["designs/t"][:2]
    np.testing.assert_allclose(pos, np.stack([(eps - 0.35) / 0.25, 1 - (tt - 0.04) / 0.08], -1))
    np.testing.assert_array_equal(t.maps["free"][4:], rows[1]["points/class/free"][:2])
    assert (t.maps["free"][:4] == CLASS_UNSET).all()


def test_fewer_than_two_varied_parameters_give_no_map_and_the_live_map_comes_every_tenth(make_spec):
    one = make_spec(parameters={"eps": {"min": 0.35, "max": 0.60, "count": 4}}, rerun={"root_loci": [0]})
    assert map_axes(one) is None and SurveyTally(one).maps is None
    spec = make_spec(chunk=1)  # 16 chunks
    t = SurveyTally(spec)
    due = []
    for done in range(1, spec.n_chunks + 1):
        t.done = done
        due.append(t.map_due())
    # Each new tenth of 16 chunks once (2, 4, 5, 7, 8, 10, 12, 13, 15), never at the end (finish logs it).
    assert [d for d, x in enumerate(due, start=1) if x] == [2, 4, 5, 7, 8, 10, 12, 13, 15]


def test_a_non_physical_root_locus_design_has_no_eigenvalues(survey):
    spec, _, chunks = survey
    rows = {k: v.copy() for k, v in chunks[1].items()}
    rows["designs/valid"][1] = 3  # design 5
    (locus,) = SurveyTally(spec).add_chunk(1, rows, done=1, elapsed=1.0)
    assert (locus.design, locus.valid, locus.eigenvalues, locus.extent) == (5, 3, {}, {})


def test_the_tally_and_palette_import_neither_rerun_nor_matplotlib():
    code = (
        "import sys, jaxmoto.outputs.tally, jaxmoto.outputs.palette; "
        "assert 'rerun' not in sys.modules and 'matplotlib' not in sys.modules, sorted(sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}  # this checkout's jaxmoto
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
