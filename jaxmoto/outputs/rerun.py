"""Live `rerun <https://rerun.io>`_ streaming of a running survey (written for and tested with rerun-sdk 0.41).

:class:`SurveyStream` is the ``stream`` that :func:`jaxmoto.survey.run_survey` calls: ``start``
once, ``log_chunk`` after every chunk is written (chunks may arrive out of order; a resumed run
sees only its remaining chunks), ``finish`` once every chunk is done.  It writes a ``.rrd`` file
(mode ``"save"``), spawns a viewer (``"spawn"``) or connects to a running one (``"connect"``),
always through its own :class:`rerun.RecordingStream`, never the global one.  This module is
the only one that imports rerun; ``import jaxmoto`` does not import it.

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
                                      speed (dark blue at the lowest to yellow at the highest).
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
                                      Colours (:data:`CLASS_COLORS`): stable green, divergent red,
                                      oscillatory blue, both purple, invalid grey, not computed
                                      black.  One map per ``speed`` index.
                                      *Grid survey*: an RGB ``Image`` (format static, pixels on
                                      ``speed``) with one pixel per grid point: column = index of
                                      p's grid value (increasing to the right), row =
                                      ``len(q) - 1 -`` index of q's value (increasing upwards);
                                      further varied parameters are taken at their first grid
                                      value (index 0).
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
                                      :data:`HISTOGRAM_BINS` equal bins from the first to the last
                                      speed, bar positions (``abscissa``) at the bin centres, m/s;
                                      values are design counts.  The final histogram is also
                                      logged at ``speed`` = 0 so it stays visible while scrubbing
                                      the speed.
``/survey/progress/points_done``      ``Scalars`` on ``chunk``/``wall_time``: (design, speed)
                                      points complete, including those of an earlier run.
``/survey/progress/points_per_second`` ``Scalars``: points computed by this run / its wall time.
``/survey/progress/chunks_done``      ``Scalars``: chunks complete (``done``).

A blueprint lays the recording out: the root loci and maps side by side on top, the histograms,
progress plots and the text log below; the time panel starts on ``speed`` for a saved file and on
``wall_time`` for a live viewer.  rerun shows only data on the selected timeline (and static
data), so switch to ``chunk`` or ``wall_time`` to follow the progress.

When a resumed run's ``finish`` finds the completed HDF5 file, it fills in from the file what
the chunks of the earlier run would have logged (map pixels, histogram counts, root loci), so
the final maps and histograms always cover the whole survey.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from . import viewer as _viewer
from .schema import CLASS_UNSET

__all__ = [
    "CLASS_COLORS",
    "HISTOGRAM_BINS",
    "MAX_SCATTER",
    "MODES",
    "SurveyStream",
    "class_colors",
    "design_eigenvalues",
]

MODES = ("save", "spawn", "connect")
#: Equal-width bins of the critical-speed histograms over the survey's speed range.
HISTOGRAM_BINS = 40
#: Most designs drawn in the map of a sampled (non-grid) survey: those with index below it.
MAX_SCATTER = 20_000
#: Class code -> RGB (uint8) of the map pixels; -2 is "not computed yet" (jaxmoto.outputs.schema.CLASS_UNSET).
CLASS_COLORS = {
    -2: (0, 0, 0),  # not computed: black
    -1: (128, 128, 128),  # invalid: grey
    0: (40, 170, 70),  # stable: green
    1: (220, 40, 40),  # divergent: red
    2: (40, 90, 230),  # oscillatory: blue
    3: (150, 60, 200),  # both: purple
}
_UNSET = CLASS_UNSET
_LUT = np.array([CLASS_COLORS[c] for c in range(-2, 4)], dtype=np.uint8)
_SPEED_RAMP = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], float)
_HIST_COLORS = [(230, 120, 30), (40, 120, 220), (150, 60, 200), (40, 170, 70), (220, 40, 40)]


def class_colors(codes) -> np.ndarray:
    """RGB colours (uint8, shape ``codes.shape + (3,)``) of class codes, per :data:`CLASS_COLORS`.

    Parameters
    ----------
    codes : array of int
        :class:`jaxmoto.StabilityClass` codes (-1 .. 3), or -2 for "not computed".
    """
    codes = np.asarray(codes, dtype=np.int64)
    if codes.size and (codes.min() < -2 or codes.max() > 3):
        raise ValueError(f"class codes must lie in -2..3, got {codes.min()}..{codes.max()}")
    return _LUT[codes + 2]


def _speed_colors(S: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, S) * (len(_SPEED_RAMP) - 1)
    lo = np.minimum(t.astype(int), len(_SPEED_RAMP) - 2)
    f = (t - lo)[:, None]
    return np.round((1 - f) * _SPEED_RAMP[lo] + f * _SPEED_RAMP[lo + 1]).astype(np.uint8)


class SurveyStream:
    """Streams a survey's progress and results to rerun (see the module docstring for the entities).

    Parameters
    ----------
    mode : {"save", "spawn", "connect"}
        ``"save"``: write a ``.rrd`` file; ``"spawn"``: start a rerun viewer listening on
        ``bind`` and stream to it over gRPC (without a display: a window-less gRPC server, see
        :mod:`jaxmoto.outputs.viewer`; it outlives the run, see :attr:`viewer`); ``"connect"``: stream
        to a running viewer over gRPC (connects out; listens on nothing).
    target : str, optional
        ``"save"``: the ``.rrd`` path (default: the HDF5 file's path with suffix ``.rrd``, set in
        :meth:`start`).  ``"connect"``: the viewer's gRPC URL (default rerun's,
        ``"rerun+http://127.0.0.1:9876/proxy"``).  ``"spawn"``: the viewer's TCP port, 1..65535
        (default 9876).
    application_id : str
        rerun application id of the recording (the viewer groups recordings by it).
    bind : str, optional
        ``"spawn"`` only: the IP address the viewer listens on.  Default ``"127.0.0.1"``: only
        processes on this machine can reach it.  Anything wider (``"0.0.0.0"``, ``"::"``, a
        network address) is an explicit choice: anyone who can reach that address and port can
        read the survey's stream and push data into the viewer.

    Raises
    ------
    ValueError
        For an unknown ``mode`` (naming it), a ``"spawn"`` target that is not a port number, a
        ``bind`` that is not an IP address, or a ``bind`` with a mode other than ``"spawn"``.

    Examples
    --------
    >>> run_survey(spec, "rake_trail.h5", stream=SurveyStream("save"))  # doctest: +SKIP
    """

    def __init__(self, mode: str = "save", target: str | None = None, *, application_id: str = "jaxmoto",
                 bind: str | None = None):  # fmt: skip
        if mode not in MODES:
            raise ValueError(f"unknown rerun stream mode {mode!r}; expected one of {', '.join(map(repr, MODES))}")
        if mode == "spawn" and target is not None:
            try:
                _viewer.check_port(target)
            except ValueError:
                raise ValueError(f"spawn mode: target must be a port number in 1..65535, got {target!r}") from None
        if bind is not None and mode != "spawn":
            raise ValueError(f"bind is the address a spawned viewer listens on: it needs mode 'spawn', not {mode!r}")
        #: Address the spawned viewer listens on (mode "spawn").
        self.bind = _viewer.check_bind(bind) if bind is not None else _viewer.LOOPBACK
        #: The started viewer (:class:`jaxmoto.outputs.viewer.Viewer`, mode "spawn", once :meth:`start`
        #: ran).  It keeps running after the survey; ``stream.viewer.stop()`` ends it.
        self.viewer = None
        self.mode = mode
        self.target = target
        self.application_id = application_id
        #: The dedicated recording (never rerun's global one).
        self.recording = rr.RecordingStream(application_id)
        #: Path of the ``.rrd`` file (mode "save"), known once :meth:`start` ran.
        self.path: Path | None = None
        self.spec = None
        self._closed = False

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
        self.model = spec.model_info
        self.controls = tuple(self.model.controls)
        self.speeds = np.asarray(spec.speed_grid(), dtype=np.float64)
        S = len(self.speeds)
        self._seen: set[int] = set()
        self._points_run = 0
        self._done = 0
        self._elapsed = 0.0
        self._decile = 0
        self._loci_done: set[int] = set()
        self._loci_wanted = tuple(sorted(set(spec.rerun.root_loci)))
        self._locus_extent = {c: np.zeros(3) for c in self.controls}
        # Histograms.
        self._edges = np.linspace(self.speeds[0], self.speeds[-1], HISTOGRAM_BINS + 1)
        self._counts = {n: np.zeros(HISTOGRAM_BINS, np.int64) for n in self.model.critical_speed_names}
        # Map.
        self._map_axes = self._choose_map_axes(spec)
        self._grid = spec.sampling.method == "grid"
        self._map = None
        if self._map_axes is not None:
            if self._grid:
                names = [a.name for a in spec.parameters]
                self._ia, self._ib = (names.index(n) for n in self._map_axes)
                na, nb = spec.grid_shape[self._ia], spec.grid_shape[self._ib]
                self._map = {c: np.full((nb, na, S), _UNSET, np.int8) for c in self.controls}
            else:
                n = min(spec.n_designs, MAX_SCATTER)
                self._map = {c: np.full((n, S), _UNSET, np.int8) for c in self.controls}
                self._scatter_values = {p: np.full(n, np.nan) for p in self._map_axes}

        if self.mode == "save":
            self.path = Path(self.target) if self.target is not None else out_path.with_suffix(".rrd")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            rec.save(self.path)
        elif self.mode == "spawn":
            port = int(self.target) if self.target is not None else _viewer.DEFAULT_PORT
            self.viewer = _viewer.start_viewer(port, self.bind)
            try:
                rec.connect_grpc(self.viewer.url)
            except Exception:
                self.viewer.stop()  # no viewer left behind that nothing streams to
                raise
            what = "gRPC server without a window (no display)" if self.viewer.headless else "viewer"
            print(f"rerun: {what} pid {self.viewer.process.pid} listening on {self.viewer.bind}:{port}"
                  + (f"; view it with `rerun {self.viewer.url}`" if self.viewer.headless else ""),
                  file=sys.stderr)  # fmt: skip
        else:
            rec.connect_grpc(self.target)  # None: rerun's default URL
        rec.send_recording_name(spec.name)
        rec.send_blueprint(self._blueprint(), make_active=True, make_default=True)

        summary = (
            f"survey {spec.name}: model {self.model.name} (base {spec.base_name}), {spec.sampling.method} sampling of "
            f"{', '.join(spec.varied) or 'no parameters'}; {spec.n_designs} designs x {S} speeds "
            f"({self.speeds[0]:g}..{self.speeds[-1]:g} m/s) = {spec.n_points} points in {spec.n_chunks} chunks of "
            f"{spec.chunk}; controls {', '.join(self.controls)}; output {out_path}"
        )
        if self._map_axes is not None:
            summary += f"; map {self._map_axes[0]} (x) vs {self._map_axes[1]} (y)"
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
        if self._map_axes is not None:
            p, q = self._map_axes
            axes = {"x_parameter": p, "y_parameter": q}
            if self._grid:
                axes["x_values"] = spec.parameters[self._ia].grid_values()
                axes["y_values"] = spec.parameters[self._ib].grid_values()
                for c in self.controls:
                    fmt = rr.components.ImageFormat(
                        width=self._map[c].shape[1],
                        height=self._map[c].shape[0],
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
        spec = self.spec
        lo = k * spec.chunk
        n = len(rows[f"points/class/{self.controls[0]}"])
        self._seen.add(int(k))
        self._points_run += n * len(self.speeds)
        self._done, self._elapsed = int(done), float(elapsed)

        for i in self._loci_wanted:
            if lo <= i < lo + n and i not in self._loci_done:
                self._log_root_locus(i, rows, i - lo)
        if self._map is not None:
            self._accumulate_map(lo, n, rows)
        for name in self._counts:
            self._counts[name] += self._histogram(rows[f"designs/critical_speed/{name}"])
        self._log_histograms(chunk=self._done, wall_time=self._elapsed)
        self._log_progress()
        if self._map is not None and self.mode != "save":
            decile = (10 * self._done) // max(spec.n_chunks, 1)
            if decile > self._decile and self._done < spec.n_chunks:
                self._decile = decile
                self._log_maps()

    def finish(self, out_path) -> None:
        """Log the final maps and histograms, then flush and close the recording.

        Parameters
        ----------
        out_path : str or Path
            The survey's HDF5 file (complete).  Only read when this stream did not see every
            chunk (a resumed run): what the earlier chunks would have logged is taken from it.
        """
        rec = self.recording
        if len(self._seen) < self.spec.n_chunks:
            if self._fill_from_file(Path(out_path)):
                self._log_histograms(chunk=self.spec.n_chunks, wall_time=self._elapsed)
        if self._map is not None:
            self._log_maps()
        self._log_histograms(speed=0)
        total = sum(int(c.sum()) for c in self._counts.values())
        rec.reset_time()
        rec.set_time("chunk", sequence=self.spec.n_chunks)
        rec.set_time("wall_time", duration=self._elapsed)
        rec.log(
            "/survey/log",
            rr.TextLog(
                f"survey {self.spec.name} complete: {self._points_run} points computed by this run in "
                f"{self._elapsed:.1f} s; {total} finite critical speeds in the histograms",
                level=rr.TextLogLevel.INFO,
            ),
        )
        rec.reset_time()
        self.close()

    # -- also public -------------------------------------------------------------------
    def close(self) -> None:
        """Flush and close the recording (idempotent; :meth:`finish` calls it).

        Call it after an interrupted run to close the ``.rrd`` file cleanly.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self.recording.flush(timeout_sec=60.0)
        except RuntimeError as exc:  # e.g. a viewer that went away; a file sink never fails here
            if self.mode == "save":
                raise
            warnings.warn(f"rerun stream: could not flush to the viewer: {exc}", RuntimeWarning, stacklevel=2)
        self.recording.disconnect()

    # -- helpers ---------------------------------------------------------------------
    @staticmethod
    def _choose_map_axes(spec):
        axes = spec.rerun.map
        if axes is None:
            axes = spec.varied[:2] if len(spec.varied) >= 2 else None
        if axes is None or axes[0] == axes[1]:
            return None
        return tuple(axes)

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
        if self._map_axes is not None:
            p, q = self._map_axes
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

    def _eigenvalues(self, source, j: int, control: str) -> np.ndarray:
        """Eigenvalues (S, n) of the design at row ``j`` of ``source`` (rows or an h5py file)."""
        path = f"points/eigenvalues/{control}"
        if path in source:
            return np.asarray(source[path][j])
        values = {name: np.float64(source[f"designs/{name}"][j]) for name in self.model.parameter_names}
        return design_eigenvalues(self.spec.model, values, self.speeds, control, base=self.spec.base_name)

    def _log_root_locus(self, i: int, source, j: int) -> None:
        rec = self.recording
        self._loci_done.add(i)
        if int(source["designs/valid"][j]) != 0:
            self._log_text(
                f"design {i} is non-physical (validity code {int(source['designs/valid'][j])}): no root locus",
                level=rr.TextLogLevel.WARN,
            )
            return
        S = len(self.speeds)
        colors = _speed_colors(S)
        for c in self.controls:
            lam = self._eigenvalues(source, j, c)
            n = lam.shape[1]
            pos = np.stack([lam.real, lam.imag], axis=-1).reshape(-1, 2)
            rec.send_columns(
                f"/survey/root_locus/{c}/design_{i}",
                indexes=[rr.TimeColumn("speed", sequence=np.arange(S))],
                columns=[
                    *rr.Points2D.columns(positions=pos, colors=np.repeat(colors, n, axis=0)).partition([n] * S),
                    *rr.AnyValues.columns(eigenvalue_real=lam.real.ravel(), eigenvalue_imag=lam.imag.ravel()).partition(
                        [n] * S
                    ),
                ],
            )
            finite = np.isfinite(lam)
            if finite.any():
                ext = self._locus_extent[c]  # [min Re, max Re, max |Im|], grown over the designs
                ext[0] = min(ext[0], lam.real[finite].min())
                ext[1] = max(ext[1], lam.real[finite].max())
                ext[2] = max(ext[2], np.abs(lam.imag[finite]).max())
                x0, x1, y = 1.05 * ext[0], 1.05 * max(ext[1], 1.0), 1.05 * max(ext[2], 1.0)
                rec.log(
                    f"/survey/root_locus/{c}/axes",
                    rr.LineStrips2D(
                        [[(x0, 0), (x1, 0)], [(0, -y), (0, y)]], colors=(160, 160, 160), labels=["Re (1/s)", "Im (1/s)"]
                    ),
                    static=True,
                )

    def _accumulate_map(self, lo: int, n: int, rows) -> None:
        spec = self.spec
        if self._grid:
            multi = np.unravel_index(np.arange(lo, lo + n), spec.grid_shape)
            keep = np.ones(n, bool)
            for a, idx in enumerate(multi):
                if a not in (self._ia, self._ib):
                    keep &= idx == 0
            if not keep.any():
                return
            nb = next(iter(self._map.values())).shape[0]
            r, col = nb - 1 - multi[self._ib][keep], multi[self._ia][keep]
            for c in self.controls:
                self._map[c][r, col] = rows[f"points/class/{c}"][keep]
        else:
            hi = min(lo + n, MAX_SCATTER)
            if hi <= lo:
                return
            for c in self.controls:
                self._map[c][lo:hi] = rows[f"points/class/{c}"][: hi - lo]
            for p in self._map_axes:
                self._scatter_values[p][lo:hi] = rows[f"designs/{p}"][: hi - lo]

    def _log_maps(self) -> None:
        rec = self.recording
        S = len(self.speeds)
        index = [rr.TimeColumn("speed", sequence=np.arange(S))]
        if self._grid:
            for c, m in self._map.items():
                rgb = class_colors(np.moveaxis(m, -1, 0))  # (S, rows, cols, 3)
                rec.send_columns(f"/survey/map/{c}", indexes=index, columns=rr.Image.columns(buffer=rgb.reshape(S, -1)))
            return
        p, q = self._map_axes
        ax = {a.name: a for a in self.spec.parameters}
        x = (self._scatter_values[p] - ax[p].min) / (ax[p].max - ax[p].min)
        y = 1.0 - (self._scatter_values[q] - ax[q].min) / (ax[q].max - ax[q].min)
        have = np.isfinite(x) & np.isfinite(y)
        N = int(have.sum())
        if N == 0:
            return
        for c, m in self._map.items():
            rec.log(
                f"/survey/map/{c}",
                rr.Points2D(np.stack([x[have], y[have]], axis=-1), radii=rr.components.Radius.ui_points(2.0)),
                rr.AnyValues(**{p: self._scatter_values[p][have], q: self._scatter_values[q][have]}),
                static=True,
            )
            colors = class_colors(m[have].T).reshape(-1, 3)  # speed-major
            rec.send_columns(
                f"/survey/map/{c}", indexes=index, columns=rr.Points2D.columns(colors=colors).partition([N] * S)
            )

    def _histogram(self, values) -> np.ndarray:
        values = np.asarray(values, dtype=np.float64)
        return np.histogram(values[np.isfinite(values)], bins=self._edges)[0]

    def _log_histograms(
        self, *, chunk: int | None = None, wall_time: float | None = None, speed: int | None = None
    ) -> None:
        rec = self.recording
        centres = 0.5 * (self._edges[1:] + self._edges[:-1])
        widths = np.diff(self._edges)
        rec.reset_time()
        if chunk is not None:
            rec.set_time("chunk", sequence=chunk)
        if wall_time is not None:
            rec.set_time("wall_time", duration=wall_time)
        if speed is not None:
            rec.set_time("speed", sequence=speed)
        for m, (name, counts) in enumerate(self._counts.items()):
            rec.log(
                f"/survey/critical_speed/{name}",
                rr.BarChart(counts, abscissa=centres, widths=widths, color=_HIST_COLORS[m % len(_HIST_COLORS)]),
            )
        rec.reset_time()

    def _log_progress(self) -> None:
        rec = self.recording
        spec = self.spec
        prior = max(self._done - len(self._seen), 0)
        points = min(spec.n_points, self._points_run + prior * spec.chunk * len(self.speeds))
        rate = self._points_run / self._elapsed if self._elapsed > 0 else math.nan
        rec.reset_time()
        rec.set_time("chunk", sequence=self._done)
        rec.set_time("wall_time", duration=self._elapsed)
        rec.log("/survey/progress/points_done", rr.Scalars(float(points)))
        rec.log("/survey/progress/points_per_second", rr.Scalars(rate))
        rec.log("/survey/progress/chunks_done", rr.Scalars(float(self._done)))
        rec.reset_time()

    def _log_text(self, text: str, *, level=rr.TextLogLevel.INFO) -> None:
        rec = self.recording
        rec.reset_time()
        rec.set_time("chunk", sequence=self._done)
        rec.set_time("wall_time", duration=self._elapsed)
        rec.log("/survey/log", rr.TextLog(text, level=level))
        rec.reset_time()

    def _fill_from_file(self, path: Path) -> bool:
        """Complete maps, histograms and root loci from the finished HDF5 file; True if it was read."""
        import h5py

        spec = self.spec
        try:
            f = h5py.File(path, "r")
        except OSError:
            return False
        with f:
            stage = f.attrs.get("stage")
            stage = stage.decode() if isinstance(stage, bytes) else stage
            if stage != "complete":
                return False
            for name in self._counts:
                self._counts[name] = self._histogram(f[f"designs/critical_speed/{name}"][:])
            if self._map is not None and self._grid:
                first = next(iter(self._map.values()))
                r, col = np.nonzero(first[..., 0] == _UNSET)
                if r.size:
                    nb = first.shape[0]
                    multi = [np.zeros(r.size, np.int64) for _ in spec.grid_shape]
                    multi[self._ia], multi[self._ib] = col, nb - 1 - r
                    idx = np.ravel_multi_index(multi, spec.grid_shape)
                    order = np.argsort(idx)
                    for c in self.controls:
                        self._map[c][r[order], col[order]] = f[f"points/class/{c}"][idx[order]]
            elif self._map is not None:
                N = next(iter(self._map.values())).shape[0]
                for c in self.controls:
                    self._map[c][:] = f[f"points/class/{c}"][:N]
                for p in self._map_axes:
                    self._scatter_values[p][:] = f[f"designs/{p}"][:N]
            for i in self._loci_wanted:
                if i not in self._loci_done:
                    self._log_root_locus(i, f, i)
        return True


def design_eigenvalues(model: str, values: dict, speeds, control: str, *, base: str | None = None) -> np.ndarray:
    """Eigenvalues (1/s) of one design over a speed grid, as the survey would store them.

    Used for the root loci when a survey does not store eigenvalues; meant for a few designs.

    Parameters
    ----------
    model : str or jaxmoto.LinearModel
        The survey's model: a built-in name, an import path or the model (:func:`jaxmoto.survey.registry.get_model`).
    values : dict of str to float
        Parameter values of the design (every parameter, or overrides of the base set).
    speeds : array of float
        Forward speeds, m/s.
    control : str
        A control of the model (``"fixed"``/``"free"``; the Whipple model has ``"free"`` only).
    base : str, optional
        Name of the base parameter set that ``values`` override (default: the model's).

    Returns
    -------
    numpy.ndarray
        ``(len(speeds), n_states)`` complex128, each row sorted by decreasing real part.
    """
    import jax.numpy as jnp

    from ..survey.kernel import host_eigenvalues, state_matrix_sweep
    from ..survey.registry import get_model

    info = get_model(model)
    p = info.base_sets[base or info.default_base](**values)
    speeds = jnp.asarray(np.asarray(speeds, dtype=np.float64))
    # The survey's own route for any model: its state matrices, then NumPy's eigvals on the host.
    return host_eigenvalues(np.asarray(state_matrix_sweep(p, speeds, model=info, control=control)))
