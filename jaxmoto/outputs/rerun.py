"""Live `rerun <https://rerun.io>`_ streaming of a running survey (written for and tested with rerun-sdk 0.41).

:class:`SurveyStream` is the ``stream`` that :func:`jaxmoto.run_survey` calls: ``start``
once, ``log_chunk`` after every chunk is written (chunks may arrive out of order; a resumed run
sees only its remaining chunks), ``finish`` once every chunk is done (the sink protocol of
:mod:`jaxmoto.outputs.sinks`).  Where the recording goes -- a ``.rrd`` file (mode ``"save"``), a
viewer it spawns (``"spawn"``) or a running one (``"connect"``) -- is
:class:`~jaxmoto.outputs.sinks.RerunSink`'s, shared with the optimiser's stream.  ``import
jaxmoto`` does not import rerun.

Only ``"spawn"`` opens a listening socket: the viewer's gRPC server, bound to 127.0.0.1 unless
``bind`` says otherwise (:mod:`jaxmoto.outputs.viewer`; ``rerun.spawn`` would bind it to 0.0.0.0).
``"connect"`` only connects out, to the URL given; ``"save"`` writes a file.

Timelines
---------
``speed``
    Sequence: the index ``j`` of the survey's speed grid (``spec.speed_grid()[j]``, m/s;
    the value itself is logged at ``/survey/speed``).
``chunk``
    Sequence: the number of chunks complete when the row was logged (``done``; 1 .. n_chunks),
    monotonic even when chunks arrive out of order.
``wall_time``
    Duration: seconds since the run (or the resumed run) started (``elapsed``).
``log_time``
    Added by rerun to every row logged with ``log`` (not to columns sent with ``send_columns``).

Entities (``<c>``: a control of the model, e.g. ``fixed``/``free``; ``<name>``: a critical speed)
------------------------------------------------------------------------------------------------
``/survey/summary``                   static ``TextLog``: the survey in one line (name, model,
                                      sampling, designs, speeds, chunks, output file).
``/survey/spec``                      static ``TextDocument``: the survey definition as JSON.
``/survey/log``                       ``TextLog`` on ``chunk``/``wall_time``: end of run, warnings.
``/survey/speed``                     ``Scalars`` on ``speed``: the speed of each index, m/s.
``/survey/root_locus/<c>/design_<i>`` ``Points2D`` on ``speed``: the eigenvalues of design ``i``
                                      (a design of ``spec.rerun.root_loci``) at speed index ``j``;
                                      x = real part, y = imaginary part, both 1/s; coloured by
                                      speed (:func:`~jaxmoto.outputs.palette.speed_colours`).
                                      Positions are float32 (rerun's ``Position2D``); the same
                                      entity carries the exact float64 values as the components
                                      ``eigenvalue_real`` and ``eigenvalue_imag`` (1/s).
                                      Eigenvalues come from the rows when the survey stores them,
                                      else they are computed for these few designs only.
                                      The view shows every speed up to the time cursor, so the
                                      locus builds up as the cursor moves.  (rerun's 2-D views
                                      draw y downwards: loci are symmetric, so nothing changes.)
``/survey/root_locus/<c>/axes``       static ``LineStrips2D``: the real and imaginary axes.
``/survey/map/<c>``                   the stability-region map over ``spec.rerun.map`` = (p, q)
                                      (default: the first two varied parameters; none with fewer).
                                      Colours :data:`~jaxmoto.outputs.palette.CLASS_COLOURS`; one map per
                                      ``speed`` index.  *Grid survey*: an RGB ``Image`` (format static,
                                      pixels on ``speed``) with one pixel per grid point: column = index of
                                      p's grid value (increasing to the right), row = ``len(q) - 1 -`` index
                                      of q's value (increasing upwards); further varied parameters are taken
                                      at their first grid value (index 0).
                                      *Sampled survey* (sobol, lhs, uniform): ``Points2D``, one
                                      point per design ``i < MAX_SCATTER`` (static positions, the
                                      colours on ``speed``), at x = (p - p.min) / (p.max - p.min),
                                      y = 1 - (q - q.min) / (q.max - q.min) (the unit square,
                                      q increasing upwards); the exact values are the float64
                                      components ``<p>`` and ``<q>`` of the same entity.  Other
                                      varied parameters are projected out.
                                      Logged in ``finish`` (in the live modes also each time
                                      another tenth of the chunks is done).
``/survey/map``                       static ``AnyValues``: ``x_parameter``, ``y_parameter`` and
                                      (grid) ``x_values``, ``y_values`` -- the axes of the maps.
``/survey/critical_speed/<name>``     ``BarChart`` on ``chunk``/``wall_time``: cumulative histogram
                                      of the critical speed ``<name>`` (NaN, i.e. none in the
                                      speed range, left out) over the designs done so far;
                                      ``HISTOGRAM_BINS`` equal bins from the first to the last
                                      speed, bar positions (``abscissa``) at the bin centres, m/s;
                                      values are design counts, bars in the critical speed's
                                      colour.  The final histogram is also logged at ``speed`` = 0
                                      so it stays visible while scrubbing the speed.
``/survey/progress/points_done``      ``Scalars`` on ``chunk``/``wall_time``: (design, speed)
                                      points complete, including those of an earlier run.
``/survey/progress/points_per_second`` ``Scalars``: points computed by this run / its wall time.
``/survey/progress/chunks_done``      ``Scalars``: chunks complete (``done``).

A blueprint lays the recording out: the root loci and maps side by side on top, the histograms,
progress plots and the text log below; the time panel starts on ``speed`` for a saved file and on
``wall_time`` for a live viewer.  rerun shows only data on the selected timeline (and static
data), so switch to ``chunk`` or ``wall_time`` to follow the progress.

A :class:`jaxmoto.outputs.tally.SurveyTally` (NumPy only) adds up what is logged.  When a resumed
run's ``finish`` finds the completed HDF5 file, it fills in from the file what the chunks of the
earlier run would have logged (map pixels, histogram counts, root loci), so the final maps and
histograms always cover the whole survey.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .palette import class_colors, critical_speed_colour, rgb, speed_colours
from .sinks import RerunSink, import_rerun
from .tally import HISTOGRAM_BINS, MAX_SCATTER, Locus, SurveyTally, design_eigenvalues

rr = import_rerun()  # the rerun extra: a one-line error naming it where it is not installed
rrb = rr.blueprint

__all__ = [
    "HISTOGRAM_BINS",
    "MAX_SCATTER",
    "SurveyStream",
    "class_colors",
    "design_eigenvalues",
]  # all but SurveyStream live in jaxmoto.outputs.palette and .tally


class SurveyStream(RerunSink):
    """Streams a survey's progress and results to rerun (see the module docstring for the entities).

    Its parameters (``mode``, ``target``, ``application_id``, ``bind``) say where the recording
    goes: :class:`jaxmoto.outputs.sinks.RerunSink`.  In mode ``"save"`` without a target the
    recording is the survey file's path with suffix ``.rrd``.

    Examples
    --------
    >>> run_survey(spec, "rake_trail.h5", stream=SurveyStream("save"))  # doctest: +SKIP
    """

    spec = None

    # -- the interface of run_survey -------------------------------------------------
    def start(self, spec, out_path) -> None:
        """Open the sink, send the blueprint and log the survey summary.

        Parameters
        ----------
        spec : jaxmoto.survey.SurveySpec
            The survey being run (with the chunk size it runs with).
        out_path : str or Path
            The survey's HDF5 file; in mode ``"save"`` without a target the recording goes to
            ``out_path.with_suffix(".rrd")``.
        """
        rec = self.recording
        out_path = Path(out_path)
        self.spec = spec
        #: What the chunks add up to (:class:`jaxmoto.outputs.tally.SurveyTally`), from :meth:`start` on.
        self.tally = tally = SurveyTally(spec)
        self.model, self.controls, self.speeds = tally.model, tally.controls, tally.speeds
        S = len(self.speeds)
        self.open(spec.name, out_path)
        rec.send_blueprint(self._blueprint(), make_active=True, make_default=True)

        summary = (
            f"survey {spec.name}: model {self.model.name} (base {spec.base_name}), {spec.sampling.method} sampling of "
            f"{', '.join(spec.varied) or 'no parameters'}; {spec.n_designs} designs x {S} speeds "
            f"({self.speeds[0]:g}..{self.speeds[-1]:g} m/s) = {spec.n_points} points in {spec.n_chunks} chunks of "
            f"{spec.chunk}; controls {', '.join(self.controls)}; output {out_path}"
        )
        if tally.axes is not None:
            summary += f"; map {tally.axes[0]} (x) vs {tally.axes[1]} (y)"
        rec.log("/survey/summary", rr.TextLog(summary, level=rr.TextLogLevel.INFO), static=True)
        rec.log(
            "/survey/spec",
            rr.TextDocument(f"```json\n{json.dumps(spec.to_dict(), indent=2)}\n```", media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        rec.send_columns(
            "/survey/speed",
            indexes=[rr.TimeColumn("speed", sequence=np.arange(S))],
            columns=rr.Scalars.columns(scalars=self.speeds),
        )
        if tally.axes is not None:
            p, q = tally.axes
            axes = {"x_parameter": p, "y_parameter": q}
            if tally.grid:
                ia, ib = tally.axis_index
                axes["x_values"] = spec.parameters[ia].grid_values()
                axes["y_values"] = spec.parameters[ib].grid_values()
                for c in self.controls:
                    fmt = rr.components.ImageFormat(
                        width=tally.maps[c].shape[1],
                        height=tally.maps[c].shape[0],
                        color_model="RGB",
                        channel_datatype="U8",
                    )
                    rec.log(f"/survey/map/{c}", rr.Image.from_fields(format=fmt), static=True)
            rec.log("/survey/map", rr.AnyValues(**axes), static=True)

    def log_chunk(self, k: int, rows: dict[str, np.ndarray], *, done: int, elapsed: float) -> None:
        """Log what chunk ``k`` adds: root loci of its designs, map pixels, histograms, progress.

        Parameters
        ----------
        k : int
            Chunk index: the rows are designs ``k * spec.chunk ...``.
        rows : dict of str to numpy.ndarray
            Dataset path (as in :mod:`jaxmoto.outputs.hdf5`) -> the chunk's rows, e.g.
            ``rows["points/class/free"]`` (n, S) int8, ``rows["designs/eps"]`` (n,),
            ``rows["designs/critical_speed/fixed"]`` (n,), and, if stored,
            ``rows["points/eigenvalues/free"]`` (n, S, n_states) complex.
        done : int
            Chunks complete so far (this one included).
        elapsed : float
            Seconds since the run started.
        """
        tally = self.tally
        for locus in tally.add_chunk(k, rows, done=done, elapsed=elapsed):
            self._log_root_locus(locus)
        self._log_histograms(chunk=tally.done, wall_time=tally.elapsed)
        self._log_progress()
        if tally.maps is not None and self.mode != "save" and tally.map_due():
            self._log_maps()

    def finish(self, out_path) -> None:
        """Log the final maps and histograms, then flush and close the recording.

        Parameters
        ----------
        out_path : str or Path
            The survey's HDF5 file (complete).  Only read when this stream did not see every
            chunk (a resumed run): what the earlier chunks would have logged is taken from it.
        """
        rec, tally = self.recording, self.tally
        if not tally.complete:
            loci = tally.fill_from_file(out_path)
            if loci is not None:
                for locus in loci:
                    self._log_root_locus(locus)
                self._log_histograms(chunk=self.spec.n_chunks, wall_time=tally.elapsed)
        if tally.maps is not None:
            self._log_maps()
        self._log_histograms(speed=0)
        total = sum(int(c.sum()) for c in tally.counts.values())
        rec.reset_time()
        rec.set_time("chunk", sequence=self.spec.n_chunks)
        rec.set_time("wall_time", duration=tally.elapsed)
        rec.log(
            "/survey/log",
            rr.TextLog(
                f"survey {self.spec.name} complete: {tally.points_run} points computed by this run in "
                f"{tally.elapsed:.1f} s; {total} finite critical speeds in the histograms",
                level=rr.TextLogLevel.INFO,
            ),
        )
        rec.reset_time()
        self.close()

    # -- helpers ---------------------------------------------------------------------
    def _blueprint(self) -> rrb.Blueprint:
        cursor_range = rrb.VisibleTimeRange(
            "speed", start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative(seq=0)
        )
        top = [
            rrb.Spatial2DView(
                origin=f"/survey/root_locus/{c}", name=f"root locus, {c} control (1/s)", time_ranges=cursor_range
            )
            for c in self.controls
        ]
        if self.tally.axes is not None:
            p, q = self.tally.axes
            top += [
                rrb.Spatial2DView(origin=f"/survey/map/{c}", name=f"{c} control: {p} (x) vs {q} (y)")
                for c in self.controls
            ]
        bars = [
            rrb.BarChartView(origin=f"/survey/critical_speed/{n}", name=f"critical speed {n} (m/s)")
            for n in self.model.critical_speed_names
        ]
        progress = rrb.Tabs(
            rrb.TimeSeriesView(origin="/survey/progress/points_per_second", name="points/s"),
            rrb.TimeSeriesView(origin="/survey/progress/points_done", name="points done"),
            rrb.TimeSeriesView(origin="/survey/progress/chunks_done", name="chunks done"),
        )
        log = rrb.TextLogView(origin="/survey", contents=["/survey/summary", "/survey/log"], name="log")
        layout = rrb.Vertical(
            rrb.Grid(*top, name="root loci and stability maps"),
            rrb.Horizontal(rrb.Grid(*bars, name="critical speeds"), rrb.Vertical(progress, log), column_shares=[3, 2]),
            row_shares=[3, 2],
        )
        timeline = "speed" if self.mode == "save" else "wall_time"
        return rrb.Blueprint(layout, rrb.TimePanel(timeline=timeline), collapse_panels=False)

    def _log_root_locus(self, locus: Locus) -> None:
        rec = self.recording
        if locus.valid != 0:
            self._log_text(f"design {locus.design} is non-physical (validity code {locus.valid}): no root locus",
                           level=rr.TextLogLevel.WARN)  # fmt: skip
            return
        S = len(self.speeds)
        colors = speed_colours(S)
        for c, lam in locus.eigenvalues.items():
            n = lam.shape[1]
            pos = np.stack([lam.real, lam.imag], axis=-1).reshape(-1, 2)
            rec.send_columns(
                f"/survey/root_locus/{c}/design_{locus.design}",
                indexes=[rr.TimeColumn("speed", sequence=np.arange(S))],
                columns=[
                    *rr.Points2D.columns(positions=pos, colors=np.repeat(colors, n, axis=0)).partition([n] * S),
                    *rr.AnyValues.columns(eigenvalue_real=lam.real.ravel(), eigenvalue_imag=lam.imag.ravel()).partition(
                        [n] * S
                    ),
                ],
            )
            if c in locus.extent:
                x0, x1, y = locus.extent[c]
                rec.log(
                    f"/survey/root_locus/{c}/axes",
                    rr.LineStrips2D(
                        [[(x0, 0), (x1, 0)], [(0, -y), (0, y)]], colors=(160, 160, 160), labels=["Re (1/s)", "Im (1/s)"]
                    ),
                    static=True,
                )

    def _log_maps(self) -> None:
        rec, tally = self.recording, self.tally
        S = len(self.speeds)
        index = [rr.TimeColumn("speed", sequence=np.arange(S))]
        if tally.grid:
            for c, m in tally.maps.items():
                rgb = class_colors(np.moveaxis(m, -1, 0))  # (S, rows, cols, 3)
                rec.send_columns(f"/survey/map/{c}", indexes=index, columns=rr.Image.columns(buffer=rgb.reshape(S, -1)))
            return
        p, q = tally.axes
        positions, have = tally.scatter_points()
        N = int(have.sum())
        if N == 0:
            return
        values = {a: tally.scatter_values[a][have] for a in (p, q)}
        for c, m in tally.maps.items():
            rec.log(
                f"/survey/map/{c}",
                rr.Points2D(positions, radii=rr.components.Radius.ui_points(2.0)),
                rr.AnyValues(**values),
                static=True,
            )
            colors = class_colors(m[have].T).reshape(-1, 3)  # speed-major
            rec.send_columns(
                f"/survey/map/{c}", indexes=index, columns=rr.Points2D.columns(colors=colors).partition([N] * S)
            )

    def _log_histograms(self, *, chunk: int | None = None, wall_time: float | None = None, speed: int | None = None):
        rec, edges = self.recording, self.tally.edges
        centres = 0.5 * (edges[1:] + edges[:-1])
        widths = np.diff(edges)
        rec.reset_time()
        if chunk is not None:
            rec.set_time("chunk", sequence=chunk)
        if wall_time is not None:
            rec.set_time("wall_time", duration=wall_time)
        if speed is not None:
            rec.set_time("speed", sequence=speed)
        for m, (name, counts) in enumerate(self.tally.counts.items()):
            colour = rgb(critical_speed_colour(name, m))
            rec.log(
                f"/survey/critical_speed/{name}", rr.BarChart(counts, abscissa=centres, widths=widths, color=colour)
            )
        rec.reset_time()

    def _log_progress(self) -> None:
        rec, tally = self.recording, self.tally
        rec.reset_time()
        rec.set_time("chunk", sequence=tally.done)
        rec.set_time("wall_time", duration=tally.elapsed)
        rec.log("/survey/progress/points_done", rr.Scalars(float(tally.points_done)))
        rec.log("/survey/progress/points_per_second", rr.Scalars(tally.points_per_second))
        rec.log("/survey/progress/chunks_done", rr.Scalars(float(tally.done)))
        rec.reset_time()

    def _log_text(self, text: str, *, level=rr.TextLogLevel.INFO) -> None:
        rec, tally = self.recording, self.tally
        rec.reset_time()
        rec.set_time("chunk", sequence=tally.done)
        rec.set_time("wall_time", duration=tally.elapsed)
        rec.log("/survey/log", rr.TextLog(text, level=level))
        rec.reset_time()
