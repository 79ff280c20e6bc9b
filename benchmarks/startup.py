"""Single-design start-up (issue 22): whole fresh processes against a bare ``import jax, jaxmoto``.

Each command is a subprocess, timed from its start to its exit, so that interpreter start-up,
imports, loading or compiling programs and computing all count:

* ``bare``: ``python -c "import jax, jaxmoto"`` (the baseline);
* ``yeh_chen``: the first ``jaxmoto.critical_speeds(jaxmoto.weir_125cc())``;
* ``whipple``: the first ``jaxmoto.whipple.critical_speeds(jaxmoto.whipple.meijaard_2007())``;
* ``analyze``: ``python -m jaxmoto analyze <the bicycles> --at 2,5,8 --json`` (no ``--out``);
* ``bicycleparameters``: where it is importable, its own script: ``Bicycle(...)`` and ``eig`` over
  200 speeds for each bicycle it can compute (not Tms, whose zero wheel radii it fails on).

Every command runs once first to warm the compilation cache (``--cache DIR``, default a fresh
temporary folder, so that the numbers are those of a warm cache of this checkout; ``--cache
default`` uses ``~/.cache/jaxmoto/xla``), then ``--repeats`` times, interleaved (bare, yeh_chen,
..., bare, yeh_chen, ...) so that a change in the machine's load hits all alike.  It prints each
command's median, min and max and the ratio of medians to ``bare``; the targets are at most 1.5x.

``python benchmarks/startup.py [--repeats 5] [--bicycles DIR] [--cache DIR|default] [--json]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1.5

BP_SCRIPT = r"""
import sys, numpy as np
from bicycleparameters import Bicycle
from pathlib import Path
folder = Path(sys.argv[1])
speeds = np.linspace(0.0, 10.0, 200)
for f in sorted(folder.glob("*Benchmark.txt")):
    name = f.name.removesuffix("Benchmark.txt")
    if name == "Tms":
        continue
    Bicycle(name, pathToData=str(folder.parent)).eig(speeds)
"""


def commands(bicycles: Path) -> dict[str, list[str]]:
    py = sys.executable
    files = sorted(str(p) for p in bicycles.glob("*.txt"))
    out = {
        "bare": [py, "-c", "import jax, jaxmoto"],
        "yeh_chen": [py, "-c", "import jax, jaxmoto; jaxmoto.configure_jax(); "
                     "jaxmoto.critical_speeds(jaxmoto.weir_125cc())"],
        "whipple": [py, "-c", "import jax, jaxmoto; jaxmoto.configure_jax(); import jaxmoto.whipple as w; "
                    "w.critical_speeds(w.meijaard_2007())"],
        "analyze": [py, "-m", "jaxmoto", "analyze", *files, "--at", "2,5,8", "--json"],
    }  # fmt: skip
    try:
        import bicycleparameters  # noqa: F401
    except ImportError:
        pass
    else:  # BicycleParameters reads <data>/bicycles/<Name>/Parameters/<Name>Benchmark.txt: lay that out
        data = Path(tempfile.mkdtemp(prefix="bp-data-"))
        for f in bicycles.glob("*Benchmark.txt"):
            name = f.name.removesuffix("Benchmark.txt")
            (data / "bicycles" / name / "Parameters").mkdir(parents=True)
            (data / "bicycles" / name / "Parameters" / f.name).write_bytes(f.read_bytes())
        out["bicycleparameters"] = [py, "-c", BP_SCRIPT, str(data / "bicycles")]
    return out


def _time(cmd, env) -> float:
    start = time.perf_counter()
    p = subprocess.run(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - start
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:4])} ... failed ({p.returncode}): {p.stderr[-2000:]}")
    return elapsed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--bicycles", type=Path, default=Path("/work/shared/bicycles"),
                    help="folder of BicycleParameters benchmark .txt files (default /work/shared/bicycles)")
    ap.add_argument("--cache", default=None,
                    help="compilation cache folder (default: a fresh one; 'default': ~/.cache)")  # fmt: skip
    ap.add_argument("--only", default=None, help="comma-separated subset of the commands (bare is always run)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not any(args.bicycles.glob("*.txt")):
        ap.error(f"no .txt files in {args.bicycles}")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    if args.cache != "default":
        env["JAXMOTO_CACHE_DIR"] = args.cache or tempfile.mkdtemp(prefix="jaxmoto-startup-xla-")
    cmds = commands(args.bicycles)
    if args.only:
        keep = {"bare", *args.only.split(",")}
        cmds = {k: v for k, v in cmds.items() if k in keep}
    for cmd in cmds.values():  # warm the cache (and the file system's)
        _time(cmd, env)
    times: dict[str, list[float]] = {k: [] for k in cmds}
    for _ in range(args.repeats):
        for name, cmd in cmds.items():
            times[name].append(_time(cmd, env))
    bare = statistics.median(times["bare"])
    rows = {k: {"median_s": statistics.median(v), "min_s": min(v), "max_s": max(v),
                "ratio": statistics.median(v) / bare} for k, v in times.items()}  # fmt: skip
    if args.json:
        print(json.dumps({"repeats": args.repeats, "target_ratio": TARGET, "commands": rows}, indent=1))
        return 0
    print(f"{'command':<18} {'median':>8} {'min':>7} {'max':>7}  ratio to bare (target <= {TARGET}x)")
    for k, r in rows.items():
        verdict = "" if k in ("bare", "bicycleparameters") else ("  met" if r["ratio"] <= TARGET else "  NOT met")
        print(f"{k:<18} {r['median_s']:>7.2f}s {r['min_s']:>6.2f}s {r['max_s']:>6.2f}s  {r['ratio']:.2f}x{verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
