"""End to end: whole ``python -m jaxmoto survey`` commands against the NumPy baseline, in one run.

What a user sees is the whole command -- interpreter and JAX start-up, the spec, compiling (or
loading the compilation cache), computing, writing and finalising the HDF5 file -- so this times
exactly that, as a subprocess, for three shapes of survey (issue #13):

* ``small``: 256 designs x 256 speeds (65,536 points), one chunk: against a bare
  ``python -c "import jax, jaxmoto"`` (the fixed cost);
* ``eigen``: 4096 x 256 = 1,048,576 points with eigenvalues stored;
* ``big``: 131,072 x 256 = 33.5M points, classes only.

The baseline is :func:`benchmarks.bench.numpy_baseline` (state matrices assembled vectorised,
``np.linalg.eigvals`` on stacks, the same classification rules) on the same designs and speeds,
in this process; for ``big`` it runs on 1/32 of the designs and is scaled linearly (it is
linear in the number of points: chunks of 65k points, nothing shared), which the report says.
Each command runs once to warm the compilation cache, then ``repeats`` times; the median is
reported, with min and max (the machine is shared and noisy).

``memory`` (``--memory``) runs classes-only CLI surveys of 1M, 10M and 100M points once each and
reports each command's peak resident memory (its own VmHWM, written as it exits), which
must stay flat in the number of points: at most two chunks are in memory (one computed while the
other is written), and finalising writes metadata only.

The targets of issue #13 are printed beside the figures: ``small`` at most 2x the bare start-up,
``eigen`` at least 5x NumPy, ``big`` at least 30x NumPy.

``python benchmarks/end_to_end.py [--shapes small,eigen,big] [--repeats 3] [--memory] [--json]``
(``python -m jaxmoto bench`` runs it after the kernel benchmark.)
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPEEDS = 256
SHAPES = {"small": (256, False), "eigen": (4096, True), "big": (131072, False)}
BASELINE_FRACTION = {"small": 1, "eigen": 1, "big": 32}
#: Issue #13's targets: (figure, bound) -- small: CLI time / bare start-up <= 2; others: NumPy / CLI >= x.
TARGETS = {"small": ("vs_bare_startup", 2.0), "eigen": ("speedup_vs_numpy", 5.0), "big": ("speedup_vs_numpy", 30.0)}
#: Points of the memory runs (classes only, 256 speeds per design).
MEMORY_POINTS = (1_000_000, 10_000_000, 100_000_000)


def spec_dict(designs: int, eigenvalues: bool) -> dict:
    """The benchmark survey (the design space of :func:`benchmarks.bench.bench_spec`)."""
    from benchmarks.bench import DESIGN_SPACE

    return {
        "name": "e2e",
        "model": "yeh_chen_1990",
        "consistent": ["H", "j", "Z1", "c1"],
        "chunk": 256,
        "overrides": {"B": 1.0},
        "speeds": {"start": 1.0, "stop": 40.0, "count": SPEEDS},
        "sampling": {"method": "sobol", "count": designs, "seed": 2026},
        "parameters": DESIGN_SPACE,
        "store": {"eigenvalues": eigenvalues},
    }  # fmt: skip


def _toml(d: dict) -> str:
    lines = []
    tables = {k: v for k, v in d.items() if isinstance(v, dict)}
    for k, v in d.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {json.dumps(v)}")
    for name, t in tables.items():
        lines.append(f"[{name}]")
        for k, v in t.items():
            if isinstance(v, dict):
                lines.append(f"{k} = {{ " + ", ".join(f"{a} = {json.dumps(b)}" for a, b in v.items()) + " }")
            else:
                lines.append(f"{k} = {json.dumps(v)}")
    return "\n".join(lines) + "\n"


#: Runs ``python -m jaxmoto ARGS`` and, however it ends, writes the process's own peak resident
#: memory (VmHWM, KiB) to the file named by the first argument.  Not ``ru_maxrss`` of the child:
#: Linux carries the parent's high-water mark over fork and exec into it.
_PEAK_WRAPPER = """
import runpy, sys
out, sys.argv = sys.argv[1], ["jaxmoto", *sys.argv[2:]]
try:
    runpy.run_module("jaxmoto", run_name="__main__", alter_sys=True)
finally:
    hwm = next(line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM"))
    open(out, "w").write(hwm)
"""


def _run(cmd: list[str], env: dict, *, rss: bool = False):
    """Wall seconds of ``cmd`` (and, with ``rss``, its peak resident memory in MB: Linux only).

    With ``rss``, ``cmd`` must be ``[python, "-m", "jaxmoto", ...]``; it runs under
    :data:`_PEAK_WRAPPER`, the same command in the same process.
    """
    with tempfile.TemporaryDirectory() as tmp:
        peak = Path(tmp) / "peak"
        if rss:
            cmd = [cmd[0], "-c", _PEAK_WRAPPER, str(peak), *cmd[3:]]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        seconds = time.perf_counter() - t0
        if proc.returncode != 0:
            tail = proc.stderr[-2000:].decode(errors="replace")
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {tail}")
        return (seconds, int(peak.read_text()) / 1024) if rss else seconds


def _stats(xs: list[float]) -> dict:
    return {"median": statistics.median(xs), "min": min(xs), "max": max(xs), "runs": len(xs)}


def machine() -> dict:
    """Machine, versions and the git commit, so that two JSON records can be compared."""
    import h5py
    import jax
    import numpy as np

    cpu = ""
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import jaxmoto

    return {
        "platform": platform.platform(), "cpu": cpu, "cores": len(os.sched_getaffinity(0)),
        "python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__,
        "h5py": h5py.__version__, "jaxmoto": jaxmoto.__version__, "backend": jax.default_backend(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "commit": _commit(),
    }  # fmt: skip


def _commit() -> str | None:
    """The checkout's git commit (with ``+dirty`` for uncommitted changes), or None outside git."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True,
                               timeout=10)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    # untracked files count too (a new module not yet added); a failed status is not "clean"
    return head.stdout.strip() + ("+dirty" if dirty.returncode != 0 or dirty.stdout.strip() else "")


def check_arguments(shapes, repeats: int) -> None:
    """``ValueError`` naming the problem for an unknown shape or fewer than one repeat."""
    unknown = [s for s in shapes if s not in SHAPES]
    if unknown:
        raise ValueError(f"unknown end-to-end shape(s) {', '.join(unknown)}: choose from small, eigen, big or none")
    if repeats < 1:
        raise ValueError(f"--repeats {repeats}: at least one timed run")


def _survey_cmd(tmp: str, name: str, d: dict) -> list[str]:
    path = Path(tmp) / f"{name}.toml"
    path.write_text(_toml(d))
    return [sys.executable, "-m", "jaxmoto", "survey", str(path), "--out", str(Path(tmp) / f"{name}.h5"),
            "--overwrite", "--no-progress"]  # fmt: skip


def main(shapes=("small", "eigen", "big"), repeats: int = 3, as_json: bool = False, memory: bool = False,
         exported_kernel: bool = True) -> dict:  # fmt: skip
    """Time the CLI surveys and the baselines; print the table (and a JSON line).

    Parameters
    ----------
    shapes : tuple of str
        Which of :data:`SHAPES` to run (empty: none).
    repeats : int
        Timed runs of each command after one warm-up run (at least 1).
    as_json : bool
        Also print every figure, the machine, the versions and the git commit as one JSON line.
    memory : bool
        Also run the :data:`MEMORY_POINTS` surveys and report their peak resident memory.
    exported_kernel : bool
        Also time ``small`` with ``JAXMOTO_EXPORTED_KERNEL=1`` (the opt-in exported kernel).

    Returns
    -------
    dict
        ``machine``, ``bare_startup_s``, ``shapes`` (per shape: ``points``, ``cli_s``, ``numpy_s``,
        ``speedup_vs_numpy``, ``vs_bare_startup``, ``target``, ``target_met``; for ``small`` also
        ``cli_exported_kernel_s`` and ``exported_kernel_vs_bare_startup``, the same command with
        ``JAXMOTO_EXPORTED_KERNEL=1``) and, with
        ``memory``, ``memory`` (per run: ``points``, ``seconds``, ``peak_rss_mb``, ``file_mb``).
    """
    check_arguments(shapes, repeats)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import jaxmoto

    jaxmoto.configure_jax()
    from benchmarks.bench import numpy_baseline
    from jaxmoto.survey.exported import ENV as EXPORTED_ENV
    from jaxmoto.survey.spec import SurveySpec

    # the default configuration, whatever this shell has set; the exported kernel separately
    env = {**os.environ, EXPORTED_ENV: "0"}
    out = {"machine": machine(), "shapes": {}}
    with tempfile.TemporaryDirectory(prefix="jaxmoto-e2e-") as tmp:
        startup = [_run([sys.executable, "-c", "import jax, jaxmoto"], env) for _ in range(repeats + 1)][1:]
        out["bare_startup_s"] = _stats(startup)
        for name in shapes:
            designs, eig = SHAPES[name]
            d = spec_dict(designs, eig)
            cmd = _survey_cmd(tmp, name, d)
            times = [_run(cmd, env) for _ in range(repeats + 1)][1:]  # the first run warms the cache
            frac = BASELINE_FRACTION[name]
            base_spec = SurveySpec.from_dict({**d, "sampling": {**d["sampling"], "count": designs // frac}})
            base = []
            for _ in range(repeats):
                _, _, seconds = numpy_baseline(base_spec, eigenvalues=eig)
                base.append(seconds * frac)
            row = {"points": designs * SPEEDS, "eigenvalues": eig, "cli_s": _stats(times), "numpy_s": _stats(base),
                   "numpy_scaled_from": f"1/{frac} of the designs" if frac > 1 else "all designs"}  # fmt: skip
            row["speedup_vs_numpy"] = row["numpy_s"]["median"] / row["cli_s"]["median"]
            row["vs_bare_startup"] = row["cli_s"]["median"] / out["bare_startup_s"]["median"]
            if name == "small" and exported_kernel:  # the fixed cost with the opt-in exported kernel
                on = {**env, EXPORTED_ENV: "1"}
                row["cli_exported_kernel_s"] = _stats([_run(cmd, on) for _ in range(repeats + 1)][1:])
                row["exported_kernel_vs_bare_startup"] = (
                    row["cli_exported_kernel_s"]["median"] / out["bare_startup_s"]["median"]
                )
            figure, bound = TARGETS[name]
            row["target"] = f"{figure} {'<=' if figure == 'vs_bare_startup' else '>='} {bound:g}"
            row["target_met"] = bool(row[figure] <= bound if figure == "vs_bare_startup" else row[figure] >= bound)
            out["shapes"][name] = row
        if memory:
            out["memory"] = []
            for points in MEMORY_POINTS:
                name = f"memory_{points}"
                cmd = _survey_cmd(tmp, name, spec_dict(points // SPEEDS, False))
                seconds, mb = _run(cmd, env, rss=True)
                h5 = Path(tmp) / f"{name}.h5"
                out["memory"].append({"points": points // SPEEDS * SPEEDS, "seconds": seconds, "peak_rss_mb": mb,
                                      "file_mb": h5.stat().st_size / 1e6})  # fmt: skip
                h5.unlink()
    _print(out)
    if as_json:
        print(json.dumps(out))
    return out


def _print(out: dict) -> None:
    s = out["bare_startup_s"]
    print("\nend to end: whole `python -m jaxmoto survey` commands (warm caches; median of the runs, min-max)")
    print(
        f"bare start-up (python -c 'import jax, jaxmoto'): {s['median']:.2f} s (min {s['min']:.2f}, max {s['max']:.2f})"
    )
    if out["shapes"]:
        print(f"{'survey':<8} {'points':>12} {'jaxmoto CLI s':>22} {'NumPy s':>22} {'ratio':>7} {'x start-up':>11}"
              "  target")  # fmt: skip
    for name, r in out["shapes"].items():
        c, n = r["cli_s"], r["numpy_s"]
        print(f"{name:<8} {r['points']:>12,} {c['median']:>8.2f} ({c['min']:.2f}-{c['max']:.2f})"
              f" {n['median']:>9.2f} ({n['min']:.2f}-{n['max']:.2f}) {r['speedup_vs_numpy']:>6.1f}x"
              f" {r['vs_bare_startup']:>10.2f}x  {r['target']} {'met' if r['target_met'] else 'NOT met'}"
              + ("" if r["numpy_scaled_from"] == "all designs" else
                 f"  (NumPy on {r['numpy_scaled_from']}, scaled)"))  # fmt: skip
        if "cli_exported_kernel_s" in r:
            e = r["cli_exported_kernel_s"]
            print(f"  {name} with JAXMOTO_EXPORTED_KERNEL=1 (no tracing): {e['median']:.2f} s "
                  f"({e['min']:.2f}-{e['max']:.2f}), {r['exported_kernel_vs_bare_startup']:.2f}x start-up")  # fmt: skip
    if out.get("memory"):
        print("peak resident memory of the command (classes only, 256 speeds per design):")
        for m in out["memory"]:
            print(f"  {m['points']:>12,} points: {m['peak_rss_mb']:7.0f} MB in {m['seconds']:.1f} s "
                  f"(file {m['file_mb']:.0f} MB)")  # fmt: skip


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shapes", default="small,eigen,big", help="comma-separated subset of small,eigen,big")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per command after a warm-up run")
    ap.add_argument("--memory", action="store_true", help="also report peak memory at 1M, 10M and 100M points")
    ap.add_argument("--no-exported-kernel", action="store_true", help="do not also time small with "
                    "JAXMOTO_EXPORTED_KERNEL=1")  # fmt: skip
    ap.add_argument("--json", action="store_true", help="also print the record as one JSON line")
    a = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks.bench import parse_shapes

    main(parse_shapes(a.shapes), a.repeats, a.json, a.memory, not a.no_exported_kernel)
