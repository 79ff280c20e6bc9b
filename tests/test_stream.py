"""rerun streaming of surveys (jaxmoto.outputs.rerun): what a run logs, read back with rerun's own reader.

rerun-sdk 0.41 has no ``rerun.dataframe`` any more; a ``.rrd`` file is read with
``rerun.chunk.RrdReader`` (chunks -> Arrow record batches), which needs nothing beyond pyarrow.
"""

from __future__ import annotations

import socket
import warnings

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
pytest.importorskip("rerun.chunk")

from jaxmoto import whipple  # noqa: E402
from jaxmoto.outputs.palette import CLASS_RGB, class_colors, critical_speed_colour, rgb, speed_colours  # noqa: E402
from jaxmoto.outputs.reader import open_survey  # noqa: E402
from jaxmoto.outputs.rerun import SurveyStream  # noqa: E402
from jaxmoto.outputs.tally import HISTOGRAM_BINS, design_eigenvalues  # noqa: E402
from jaxmoto.survey.kernel import compute_chunk  # noqa: E402
from jaxmoto.survey.run import run_survey  # noqa: E402
from jaxmoto.survey.spec import SurveySpec  # noqa: E402

ROOT_LOCI = [0, 5]


@pytest.fixture(scope="module")
def make_spec(stream_survey):
    """``make_spec(**changes) -> SurveySpec``: conftest's ``stream_survey`` with the root loci this
    file checks."""
    return lambda **changes: SurveySpec.from_dict(stream_survey(rerun={"root_loci": ROOT_LOCI}, **changes))


def _rows(rrd, entity: str) -> list[dict]:
    """Every row logged to ``entity`` (static rows flagged), in logging order."""
    out = []
    for chunk in rr.chunk.RrdReader(rrd).stream().filter(content=entity):
        if chunk.entity_path != entity:
            continue
        out += [dict(r, static=chunk.is_static) for r in chunk.to_record_batch().to_pylist()]
    return sorted(out, key=lambda r: r["rerun.controls.RowId"])


def _entities(rrd) -> set[str]:
    return {c.entity_path for c in rr.chunk.RrdReader(rrd).stream()}


def _at(rows, timeline, value, component):
    """The latest value of ``component`` logged at ``timeline`` = ``value``."""
    hits = [r[component] for r in rows if r.get(timeline) == value and r.get(component) is not None]
    assert hits, f"nothing logged at {timeline} = {value} for {component}"
    return hits[-1]


def _image(rrd, control, j):
    fmt = _at(_rows(rrd, f"/survey/map/{control}"), "static", True, "Image:format")[0]
    buf = _at(_rows(rrd, f"/survey/map/{control}"), "speed", j, "Image:buffer")[0]
    return np.asarray(buf, np.uint8).reshape(fmt["height"], fmt["width"], 3)


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory, make_spec):
    spec = make_spec()
    out = run_survey(spec, tmp_path_factory.mktemp("grid") / "s.h5", stream=SurveyStream("save"), progress=False)
    return spec, out, out.with_suffix(".rrd")


def test_save_mode_writes_the_rrd_next_to_the_hdf5_file_with_every_documented_entity(grid_run):
    spec, out, rrd = grid_run
    assert rrd == out.with_suffix(".rrd")
    assert rrd.exists()
    expected = {"/survey/summary", "/survey/spec", "/survey/speed", "/survey/map", "/survey/log"}
    for c in ("fixed", "free"):
        expected |= {f"/survey/root_locus/{c}/design_{i}" for i in ROOT_LOCI}
        expected |= {f"/survey/root_locus/{c}/axes", f"/survey/map/{c}"}
    expected |= {f"/survey/critical_speed/{n}" for n in spec.model_info.critical_speed_names}
    expected |= {f"/survey/progress/{n}" for n in ("points_done", "points_per_second", "chunks_done")}
    assert expected <= _entities(rrd)


def test_root_locus_points_equal_the_stored_eigenvalues(grid_run):
    spec, out, rrd = grid_run
    res = open_survey(out)
    for c in ("fixed", "free"):
        for i in ROOT_LOCI:
            rows = _rows(rrd, f"/survey/root_locus/{c}/design_{i}")
            assert sorted(r["speed"] for r in rows) == list(range(spec.speeds.count))
            for j in (0, 5, 11):
                lam = res.points["eigenvalues"][c][i, j]
                re = np.asarray(_at(rows, "speed", j, "eigenvalue_real"))
                im = np.asarray(_at(rows, "speed", j, "eigenvalue_imag"))
                np.testing.assert_allclose(re, lam.real, rtol=0, atol=1e-12)
                np.testing.assert_allclose(im, lam.imag, rtol=0, atol=1e-12)
                # The drawn positions are rerun's float32 Position2D: x = Re, y = Im.
                pos = np.asarray(_at(rows, "speed", j, "Points2D:positions"))
                np.testing.assert_allclose(pos, np.stack([lam.real, lam.imag], -1), rtol=1e-6, atol=1e-6)


def test_speed_values_are_logged_on_the_speed_index_timeline(grid_run):
    spec, _, rrd = grid_run
    rows = _rows(rrd, "/survey/speed")
    got = [(r["speed"], r["Scalars:scalars"][0]) for r in rows]
    assert got == list(enumerate(spec.speed_grid()))


def test_palette_is_fixed():
    assert class_colors([-2, -1, 0, 1, 2, 3]).tolist() == [list(CLASS_RGB[k]) for k in range(-2, 4)]
    assert CLASS_RGB[-2] == (0, 0, 0)  # not computed: black
    r, g, b = (np.array([CLASS_RGB[k] for k in range(4)]).T).astype(int)
    assert g[0] > max(r[0], b[0]) and r[1] > max(g[1], b[1]) and b[2] > max(r[2], g[2])  # green, red, blue
    assert r[3] > g[3] and b[3] > g[3]  # purple
    with pytest.raises(ValueError, match=r"-2\.\.3"):
        class_colors([4])


def _rgb(packed) -> np.ndarray:
    """rerun's packed 0xRRGGBBAA colours -> (..., 3) RGB."""
    rgba = np.asarray(packed, dtype=np.uint32)
    return np.stack([(rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255], -1)


def test_root_loci_are_coloured_by_viridis_and_histograms_by_the_critical_speed_colours(grid_run):
    spec, _, rrd = grid_run
    ramp = speed_colours(spec.speeds.count)
    assert tuple(ramp[0]) == (68, 1, 84) and tuple(ramp[-1]) == (253, 231, 37)  # viridis' ends
    rows = _rows(rrd, "/survey/root_locus/free/design_0")
    for j in (0, 5, 11):
        assert (_rgb(_at(rows, "speed", j, "Points2D:colors")) == ramp[j]).all()
    for k, name in enumerate(spec.model_info.critical_speed_names):
        color = _at(_rows(rrd, f"/survey/critical_speed/{name}"), "speed", 0, "BarChart:color")
        assert tuple(_rgb(color).ravel()) == rgb(critical_speed_colour(name, k))


def test_final_map_pixels_have_the_palette_colour_of_the_stored_classes(grid_run):
    spec, out, rrd = grid_run
    res = open_survey(out)
    n_eps, n_t = spec.grid_shape
    for c in ("fixed", "free"):
        for j in (0, 6, 11):
            img = _image(rrd, c, j)
            assert img.shape == (n_t, n_eps, 3)
            # Column = eps index (to the right), row = n_t - 1 - t index (t upwards).
            for ie, it in [(0, 0), (3, 0), (0, 3), (2, 1), (3, 3)]:
                code = int(res.points["class"][c][np.ravel_multi_index((ie, it), spec.grid_shape), j])
                assert tuple(img[n_t - 1 - it, ie]) == CLASS_RGB[code]
            design = np.ravel_multi_index(np.meshgrid(np.arange(n_eps), np.arange(n_t)[::-1]), spec.grid_shape)
            np.testing.assert_array_equal(img, class_colors(res.points["class"][c][design, j]))


def test_histogram_counts_sum_to_the_number_of_finite_critical_speeds(grid_run):
    spec, out, rrd = grid_run
    res = open_survey(out)
    edges = np.linspace(spec.speeds.start, spec.speeds.stop, HISTOGRAM_BINS + 1)
    for name, v in res.designs["critical_speed"].items():
        rows = _rows(rrd, f"/survey/critical_speed/{name}")
        by_chunk = [r for r in rows if r.get("chunk") is not None]
        assert [r["chunk"] for r in by_chunk] == [1, 2, 3, 4]
        totals = [sum(r["BarChart:values"][0]["buffer"]) for r in by_chunk]
        assert totals == sorted(totals)  # cumulative
        final = np.asarray(_at(rows, "chunk", spec.n_chunks, "BarChart:values")[0]["buffer"])
        assert final.sum() == np.isfinite(v).sum()
        np.testing.assert_array_equal(final, np.histogram(v[np.isfinite(v)], bins=edges)[0])
        np.testing.assert_array_equal(_at(rows, "speed", 0, "BarChart:values")[0]["buffer"], final)
        centres = _at(rows, "chunk", spec.n_chunks, "BarChart:abscissa")[0]["buffer"]
        np.testing.assert_allclose(centres, 0.5 * (edges[1:] + edges[:-1]))


def test_progress_counts_points_and_chunks_on_the_chunk_timeline(grid_run):
    spec, _, rrd = grid_run
    chunks = [(r["chunk"], r["Scalars:scalars"][0]) for r in _rows(rrd, "/survey/progress/chunks_done")]
    assert chunks == [(k, float(k)) for k in range(1, spec.n_chunks + 1)]
    points = [r["Scalars:scalars"][0] for r in _rows(rrd, "/survey/progress/points_done")]
    assert points == [k * spec.chunk * spec.speeds.count for k in range(1, spec.n_chunks + 1)]
    rows = _rows(rrd, "/survey/progress/points_per_second")
    assert len(rows) == spec.n_chunks  # one throughput sample per chunk (all() of nothing is True)
    assert all(r["Scalars:scalars"][0] > 0 and r["wall_time"] is not None for r in rows)


def test_blueprint_and_survey_summary_are_in_the_recording(grid_run):
    spec, out, rrd = grid_run
    reader = rr.chunk.RrdReader(rrd)
    assert len(reader.blueprints()) == 1
    texts = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith(("display_name", "timeline")):
                texts += [t for v in batch.column(name).to_pylist() if v for t in v]
    assert {"root locus, free control (1/s)", "free control: eps (x) vs t (y)", "points/s"} <= set(texts)
    assert "critical speed free_oscillatory (m/s)" in texts and "speed" in texts  # time panel starts on speed
    summary = _rows(rrd, "/survey/summary")[-1]["TextLog:text"][0]
    assert spec.name in summary and f"{spec.n_designs} designs" in summary and str(out) in summary


def test_unknown_mode_is_a_value_error_naming_it():
    with pytest.raises(ValueError, match="'serve'"):
        SurveyStream("serve")
    with pytest.raises(ValueError, match="port"):
        SurveyStream("spawn", "not-a-port")


def test_the_survey_and_the_optimiser_open_their_recordings_through_one_rerun_sink(tmp_path):
    from jaxmoto.optimization.stream import OptimizeStream
    from jaxmoto.outputs.sinks import RerunSink

    for stream_class in (SurveyStream, OptimizeStream):
        assert issubclass(stream_class, RerunSink)
        with pytest.raises(ValueError, match=r"unknown rerun stream mode 'serve'; expected one of 'save', 'spawn'"):
            stream_class("serve")
        with pytest.raises(ValueError, match=r"spawn mode: target must be a port number in 1\.\.65535, got 'x'"):
            stream_class("spawn", "x")
        with pytest.raises(ValueError, match="bind is the address a spawned viewer listens on"):
            stream_class("save", bind="127.0.0.1")
    # save without a target: beside the run's file; a run that writes none must name one
    sink = RerunSink("save")
    sink.open("beside", tmp_path / "run.h5")
    sink.close()
    assert sink.path == tmp_path / "run.rrd" and sink.path.stat().st_size > 0
    with pytest.raises(ValueError, match=r"needs the \.rrd path as target when the run writes no file"):
        RerunSink("save").open("nowhere", None)


def test_a_survey_without_stored_eigenvalues_still_logs_computed_root_loci(grid_run, tmp_path, make_spec):
    _, with_eig, _ = grid_run
    # max_real stored, eigenvalues not: the file and the chunks' rows have no eigenvalues, so the
    # stream computes the loci itself, as without max_real; and the kernel is the one grid_run
    # compiled (it computes eigenvalues for max_real), not a second compilation.
    spec = make_spec(store={"eigenvalues": False, "max_real": True})
    out = run_survey(spec, tmp_path / "s.h5", stream=SurveyStream("save"), progress=False)
    stored = open_survey(with_eig).points["eigenvalues"]
    assert "eigenvalues" not in open_survey(out).points
    for c in ("fixed", "free"):
        for i in ROOT_LOCI:
            rows = _rows(out.with_suffix(".rrd"), f"/survey/root_locus/{c}/design_{i}")
            assert len(rows) == spec.speeds.count
            for r in rows:
                lam = stored[c][i, r["speed"]]
                np.testing.assert_allclose(r["eigenvalue_real"], lam.real, rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(r["eigenvalue_imag"], lam.imag, rtol=1e-9, atol=1e-9)


def test_chunks_out_of_order_give_the_same_map_and_histograms(grid_run, tmp_path):
    spec, _, full = grid_run
    stream = SurveyStream("save", str(tmp_path / "rev.rrd"))
    stream.start(spec, tmp_path / "unused.h5")
    for done, k in enumerate(reversed(range(spec.n_chunks)), start=1):
        stream.log_chunk(k, compute_chunk(spec, k)[0], done=done, elapsed=0.1 * done)
    stream.finish(tmp_path / "unused.h5")
    assert stream.path == tmp_path / "rev.rrd"
    for c in ("fixed", "free"):
        np.testing.assert_array_equal(_image(stream.path, c, 4), _image(full, c, 4))
    for name in spec.model_info.critical_speed_names:
        a = _at(_rows(stream.path, f"/survey/critical_speed/{name}"), "speed", 0, "BarChart:values")
        b = _at(_rows(full, f"/survey/critical_speed/{name}"), "speed", 0, "BarChart:values")
        assert a == b


def test_a_resumed_run_completes_maps_histograms_and_root_loci_from_the_finished_file(grid_run, tmp_path):
    spec, out, full = grid_run
    stream = SurveyStream("save", str(tmp_path / "resumed.rrd"))
    stream.start(spec, out)
    for done, k in ((3, 2), (4, 3)):  # chunks 0 and 1 were done by the interrupted run
        stream.log_chunk(k, compute_chunk(spec, k)[0], done=done, elapsed=1.0)
    stream.finish(out)
    for c in ("fixed", "free"):
        np.testing.assert_array_equal(_image(stream.path, c, 7), _image(full, c, 7))
        rows = _rows(stream.path, f"/survey/root_locus/{c}/design_0")  # design 0 is in chunk 0
        np.testing.assert_allclose(
            _at(rows, "speed", 3, "eigenvalue_real"), open_survey(out).points["eigenvalues"][c][0, 3].real, atol=1e-12
        )
    res = open_survey(out)
    for name, v in res.designs["critical_speed"].items():
        final = _at(_rows(stream.path, f"/survey/critical_speed/{name}"), "speed", 0, "BarChart:values")
        assert sum(final[0]["buffer"]) == np.isfinite(v).sum()


def test_a_sampled_survey_maps_designs_as_points_coloured_by_class(tmp_path, make_spec):
    spec = make_spec(
        sampling={"method": "sobol", "count": 8, "seed": 3},
        parameters={"eps": {"min": 0.35, "max": 0.60}, "t": {"min": 0.04, "max": 0.12}},
    )
    out = run_survey(spec, tmp_path / "s.h5", stream=SurveyStream("save"), progress=False)
    res = open_survey(out)
    rows = _rows(out.with_suffix(".rrd"), "/survey/map/free")
    static = [r for r in rows if r["static"]][-1]
    np.testing.assert_allclose(static["eps"], res.designs["eps"], rtol=0, atol=0)
    pos = np.asarray(static["Points2D:positions"])
    np.testing.assert_allclose(pos[:, 0], (res.designs["eps"] - 0.35) / 0.25, atol=1e-6)
    np.testing.assert_allclose(pos[:, 1], 1 - (res.designs["t"] - 0.04) / 0.08, atol=1e-6)
    for j in (0, 9):
        rgba = np.asarray(_at(rows, "speed", j, "Points2D:colors"), dtype=np.uint32)
        rgb = np.stack([(rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255], -1)
        np.testing.assert_array_equal(rgb, class_colors(res.points["class"]["free"][:, j]))


def test_connect_mode_streams_to_a_grpc_server_and_flushes_cleanly(grid_run):
    spec = grid_run[0]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = rr.RecordingStream("jaxmoto_test_server")
    url = server.serve_relay(grpc_port=port)
    try:
        stream = SurveyStream("connect", url)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a failed flush to the server is a RuntimeWarning
            stream.start(spec, grid_run[1])
            stream.log_chunk(0, compute_chunk(spec, 0)[0], done=1, elapsed=0.5)  # also a progressive map
            stream.finish(grid_run[1])  # reads the complete file for the 3 chunks it did not see
    finally:
        server.disconnect()


def test_computed_whipple_eigenvalues_match_the_survey_kernel():
    spec = SurveySpec.from_dict(
        {
            "name": "w",
            "model": "whipple_meijaard_2007",
            "chunk": 2,
            "speeds": {"start": 1.0, "stop": 10.0, "count": 5},
            "parameters": {"c": {"values": [0.06, 0.1]}},
            "store": {"eigenvalues": True},
        }
    )
    rows, _ = compute_chunk(spec, 0)
    names = spec.model_info.parameter_names
    for i in range(2):
        values = {n: rows[f"designs/{n}"][i] for n in names}
        lam = design_eigenvalues(spec.model, values, spec.speed_grid(), "free")
        np.testing.assert_allclose(lam, rows["points/eigenvalues/free"][i], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(lam[2], whipple.eigenvalues(whipple.meijaard_2007(**values), 5.5), atol=1e-12)
