"""Shared driver of the survey scripts: run a survey to results/<name>/ (HDF5, .rrd), then plot.

Each script calls :func:`run_script` with its :class:`jaxmoto.survey.SurveySpec` and a function
that draws its figures from the result.  Options: ``--out-dir DIR``, ``--workers N`` (default:
one per core on CPU, one on a GPU), ``--resume``, ``--no-rerun``, ``--quick`` (a much smaller version of the same
survey, for smoke tests).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

import jaxmoto

jaxmoto.configure_jax()  # an entry point: float64 and the compilation cache

from jaxmoto.executors import LocalExecutor  # noqa: E402
from jaxmoto.outputs.reader import open_survey  # noqa: E402
from jaxmoto.outputs.summary import summarise  # noqa: E402
from jaxmoto.survey.run import SurveyInterrupted, run_survey  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]



def _stream(module: str, name: str):
    """A rerun stream saving beside the output file; without the rerun extra, None and a note that
    says how to install it (the survey's HDF5 file and figures do not need rerun)."""
    import importlib

    try:
        return getattr(importlib.import_module(module), name)("save")
    except RuntimeError as exc:
        print(f"note: no .rrd recording: {exc}", file=sys.stderr)
        return None

def default_workers() -> int:
    """One worker process per usable core on a CPU backend; one on a GPU.

    On a GPU every extra process would start its own CUDA context and preallocate most of the
    device memory, and one process already keeps the device busy.
    """
    import jax

    if jax.default_backend() != "cpu":
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def run_script(make_spec, figures, argv=None, description=""):
    """Parse the common options, run the survey (``make_spec(quick) -> SurveySpec``), draw figures."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out-dir", type=Path, help="output folder (default results/<name>/)")
    ap.add_argument("--workers", type=int, default=default_workers(), help="worker processes (default: cores on CPU)")
    ap.add_argument("--resume", action="store_true", help="continue an interrupted run")
    ap.add_argument("--no-rerun", action="store_true", help="do not write the .rrd recording")
    ap.add_argument("--quick", action="store_true", help="a small version of the survey (smoke test)")
    args = ap.parse_args(argv)
    spec = make_spec(args.quick)
    out_dir = args.out_dir or ROOT / "results" / spec.name
    out_dir.mkdir(parents=True, exist_ok=True)
    h5 = out_dir / f"{spec.name}.h5"
    stream = None
    if not args.no_rerun:
        stream = _stream("jaxmoto.outputs.rerun", "SurveyStream")
    t0 = time.perf_counter()
    try:
        run_survey(
            spec, h5, resume=args.resume, overwrite=not args.resume, executor=LocalExecutor(args.workers), stream=stream
        )
    except SurveyInterrupted as exc:  # the file is consistent: say how to continue, exit as the signal would
        words = ["python", sys.argv[0], *(sys.argv[1:] if argv is None else argv)]
        words += [] if "--resume" in words else ["--resume"]
        print(f"{exc}; continue with: {shlex.join(words)}", file=sys.stderr)
        raise SystemExit(exc.exit_status) from None
    wall = time.perf_counter() - t0
    result = open_survey(h5)
    written = []
    for name, fig in figures(result).items():
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=110)
        written.append(path.name)
    summary = summarise(h5, result)
    summary["wall_seconds"] = round(wall, 2)
    summary["figures"] = written
    summary["rrd"] = str(h5.with_suffix(".rrd")) if stream is not None else None
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return summary


def run_optimisation_script(make_spec, report, argv=None, description=""):
    """Optimise ``make_spec(quick)`` (a spec with an ``[objective]``) with :func:`jaxmoto.optimize`,
    write ``results/<name>/<name>.optimize.h5`` and ``.rrd``, print ``report(result)`` (Markdown
    tables) and the best design as TOML ``[overrides]``; options ``--out-dir``, ``--no-rerun``, ``--quick``."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out-dir", type=Path, help="output folder (default results/<name>/)")
    ap.add_argument("--no-rerun", action="store_true", help="do not write the .rrd recording")
    ap.add_argument("--quick", action="store_true", help="a small version (smoke test)")
    args = ap.parse_args(argv)
    spec = make_spec(args.quick)
    out_dir = args.out_dir or ROOT / "results" / spec.name
    out_dir.mkdir(parents=True, exist_ok=True)
    h5 = out_dir / f"{spec.name}.optimize.h5"
    stream = None
    if not args.no_rerun:
        stream = _stream("jaxmoto.optimization.stream", "OptimizeStream")  # saved beside h5
    t0 = time.perf_counter()
    result = jaxmoto.optimize(spec, h5, overwrite=True, stream=stream)
    wall = time.perf_counter() - t0
    text = report(result)
    print(text)
    print(f"wall time {wall:.1f} s (sampling {result.seconds['sampling']:.1f} s incl. compilation, descent "
          f"{result.seconds['descent']:.1f} s, independent check {result.seconds['check']:.1f} s); {h5}\n")  # fmt: skip
    print(result.overrides_toml())
    summary = {"objective": spec.objective.describe(), "best": result.best, "value": result.value,
               "independent_value": result.independent_value, "wall_seconds": round(wall, 2),
               "seconds": result.seconds, "file": str(h5), "report": text}  # fmt: skip
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return result
