"""HDF5 filters for survey files: write and read cost and size of each, on a real survey's data.

``python benchmarks/filters.py [--designs 1024] [--classes-only] [--from FILE] [--json]``: runs a
Sobol survey of the benchmark space (256 speeds; eigenvalues stored unless ``--classes-only``), or
reads the survey file ``FILE``, then writes its datasets in HDF5 chunks of one survey chunk with
each filter -- none, shuffle + lzf, deflate 1, shuffle + deflate 1, shuffle + deflate 4
(jaxmoto's default before), and zstd and blosc(lz4) when hdf5plugin is installed -- and reports,
per group of datasets (codes, per-design floats, per-point floats), the CPU seconds of writing
(flush included) and reading, MB/s of CPU, and the size against the raw data; then the whole file
with jaxmoto's choice (:func:`jaxmoto.outputs.storage.compressed`).  CPU time rather than wall
time, because the compressors are single-threaded and the machine may be shared.  Each figure is
the median of three passes.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np


def _filters() -> dict[str, dict]:
    out = {
        "none": {},
        "shuffle+lzf": {"compression": "lzf", "shuffle": True},
        "deflate1": {"compression": "gzip", "compression_opts": 1},
        "shuffle+deflate1": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
        "shuffle+deflate4": {"compression": "gzip", "compression_opts": 4, "shuffle": True},
    }
    try:
        import hdf5plugin
    except ImportError:  # optional: pip install hdf5plugin (the "bench" extra)
        return out
    out["zstd3"] = dict(hdf5plugin.Zstd(clevel=3))
    out["blosc-lz4"] = dict(hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))
    return out


def survey_data(designs: int, eigenvalues: bool, source: str | None = None) -> tuple[dict[str, np.ndarray], int]:
    """Every chunk-written dataset of a real survey (the benchmark space), and its chunk size."""
    if source is None:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        import jaxmoto

        jaxmoto.configure_jax()
        from benchmarks.end_to_end import spec_dict
        from jaxmoto.survey.run import run_survey
        from jaxmoto.survey.spec import SurveySpec

        tmp = tempfile.TemporaryDirectory()
        source = str(Path(tmp.name) / "f.h5")
        run_survey(SurveySpec.from_dict(spec_dict(designs, eigenvalues)), source, progress=False)
    out = {}
    with h5py.File(source, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset)
                     and n.startswith(("designs/", "points/")) and n != "points/speed" else None)  # fmt: skip
        return out, int(f.attrs["chunk_size"])


def group(path: str, dtype) -> str:
    if path.startswith("points/") and dtype.kind in "fc":
        return "per-point floats"
    return "per-design floats" if dtype.kind == "f" else "codes"


def _write(path, data, rows, opts_of) -> tuple[float, float, int, float]:
    c0, t0 = time.process_time(), time.perf_counter()
    with h5py.File(path, "w") as f:
        for k, v in data.items():
            ds = f.create_dataset(k, shape=v.shape, dtype=v.dtype, chunks=(min(rows, v.shape[0]), *v.shape[1:]),
                                  **opts_of(k))  # fmt: skip
            for lo in range(0, v.shape[0], rows):  # chunk by chunk, as a survey writes
                ds[lo : lo + rows] = v[lo : lo + rows]
        f.flush()
    cw, tw = time.process_time() - c0, time.perf_counter() - t0
    with h5py.File(path, "r") as f:
        size = sum(f[k].id.get_storage_size() for k in data)
    c0 = time.process_time()
    with h5py.File(path, "r") as f:
        for k in data:
            f[k][()]
    return cw, tw, size, time.process_time() - c0


def _median(runs) -> dict:
    cw, tw, size, cr = (statistics.median(x) for x in zip(*runs, strict=True))
    return {"write_cpu_s": cw, "write_wall_s": tw, "stored_MB": size / 1e6, "read_cpu_s": cr}


def measure(data: dict[str, np.ndarray], rows: int) -> dict:
    """Per group and filter, and the whole file with jaxmoto's choice (median of 3 passes)."""
    from jaxmoto.outputs.schema import DatasetSpec
    from jaxmoto.outputs.storage import DEFLATE_LEVEL, compressed

    groups: dict[str, dict] = {}
    for k, v in data.items():
        groups.setdefault(group(k, v.dtype), {})[k] = v
    out = {"raw_MB": sum(v.nbytes for v in data.values()) / 1e6, "chunk_rows": rows, "groups": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for g, part in groups.items():
            raw = sum(v.nbytes for v in part.values())
            res = {}
            for name, opts in _filters().items():
                r = _median([_write(Path(tmp) / f"{name}.h5", part, rows, lambda k, o=opts: o) for _ in range(3)])
                r["ratio"] = r["stored_MB"] * 1e6 / raw
                r["write_MB_per_cpu_s"] = raw / 1e6 / max(r["write_cpu_s"], 1e-9)
                res[name] = r
            out["groups"][g] = {"raw_MB": raw / 1e6, "datasets": len(part), "filters": res}
        gz = {"compression": "gzip", "compression_opts": DEFLATE_LEVEL}

        def opts_of(k):
            return gz if compressed(DatasetSpec(k, data[k].shape, data[k].dtype.str, 0, "", "")) else {}

        r = _median([_write(Path(tmp) / "jaxmoto.h5", data, rows, opts_of) for _ in range(3)])
        r["ratio"] = r["stored_MB"] / out["raw_MB"]
        out["jaxmoto_default"] = r
    return out


def _print(res: dict, label: str) -> None:
    print(f"{label}: raw {res['raw_MB']:.1f} MB, HDF5 chunks of {res['chunk_rows']} designs; CPU seconds, median of 3")
    print(f"  {'group':<18} {'filter':<17} {'write s':>8} {'MB/s':>6} {'read s':>7} {'size':>6}")
    for g, gr in res["groups"].items():
        for name, f in gr["filters"].items():
            head = f"{g} ({gr['raw_MB']:.1f} MB)" if name == "none" else ""
            print(f"  {head:<18} {name:<17} {f['write_cpu_s']:>8.2f} {f['write_MB_per_cpu_s']:>6.0f} "
                  f"{f['read_cpu_s']:>7.2f} {f['ratio']:>6.3f}")  # fmt: skip
    j = res["jaxmoto_default"]
    print(f"  whole file, jaxmoto's choice: write {j['write_cpu_s']:.2f} s CPU ({j['write_wall_s']:.2f} s wall), "
          f"read {j['read_cpu_s']:.2f} s, size {j['ratio']:.3f} of raw")  # fmt: skip


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=1024, help="designs of the survey run (x 256 speeds)")
    ap.add_argument("--classes-only", action="store_true", help="store classes only, not eigenvalues")
    ap.add_argument("--from", dest="source", help="read this survey file instead of running one")
    ap.add_argument("--json", action="store_true", help="also print the results as one JSON line")
    a = ap.parse_args()
    data, rows = survey_data(a.designs, not a.classes_only, a.source)
    res = measure(data, rows)
    _print(res, a.source or f"{a.designs} designs x 256 speeds" + (", classes only" if a.classes_only else ""))
    if a.json:
        print(json.dumps(res))
