"""The survey file is a netCDF-4 file with CF attributes: xarray (h5netcdf) and netCDF-C
open it -- running or finished -- with named dimensions, units, long names and CF flags; a file of
a schema version not read is a one-line error."""

import json
import os
import signal

import h5py
import numpy as np
import pytest
import xarray as xr

import jaxmoto
from jaxmoto.outputs.reader import NotASurveyFile, open_survey
from jaxmoto.outputs.schema import SCHEMA_VERSION, dimensions, dims_of, flag_meanings, layout
from jaxmoto.survey.run import SurveyInterrupted, run_survey
from jaxmoto.survey.spec import SurveySpec


@pytest.fixture(scope="module")
def spec_dict(sobol_survey):
    """The Sobol survey (conftest) with 12 designs: 4 chunks, so an interrupted run leaves some."""
    return sobol_survey(name="netcdf", sampling={"method": "sobol", "count": 12, "seed": 5})


SCALE_ATTRS = {"DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME", "_Netcdf4Dimid", "_Netcdf4Coordinates"}


@pytest.fixture(scope="module")
def finished(spec_dict, tmp_path_factory):
    path = tmp_path_factory.mktemp("nc") / "s.h5"
    run_survey(SurveySpec.from_dict(spec_dict), path, progress=False)
    return path


@pytest.fixture(scope="module")
def staged(spec_dict, tmp_path_factory):
    """A running file: the survey interrupted (as by Ctrl-C) after its first chunks."""
    path = tmp_path_factory.mktemp("nc") / "staged.h5"
    sizes = []

    def interrupt(k):
        sizes.append(os.path.getsize(path))
        signal.raise_signal(signal.SIGINT)  # run_survey's handler stops after the chunk in flight

    with pytest.raises(SurveyInterrupted):
        run_survey(SurveySpec.from_dict(spec_dict), path, progress=False, on_chunk=interrupt)
    return path, sizes


def h5_datasets(path, under=("designs/", "points/", "chunks/")):
    """Every data-carrying dataset (not the data-less dimension scales at the root)."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) and n.startswith(under) else None
        )
    return out


def check_netcdf_view(path):
    """xarray (h5netcdf) opens every dataset with named dimensions of the right sizes, CF units,
    long_name and flags, and exactly the values h5py reads."""
    raw = h5_datasets(path)
    with xr.open_datatree(path, engine="h5netcdf") as tree, h5py.File(path, "r") as f:
        assert tree.attrs["Conventions"].startswith("CF-") and tree.attrs["title"]
        assert int(tree.attrs["schema_version"]) == SCHEMA_VERSION == 6
        for name, want in raw.items():
            v = tree[name]
            assert v.dims == dims_of(name, want.ndim), name
            assert v.shape == want.shape and v.dtype == want.dtype, name
            assert np.array_equal(v.values, want, equal_nan=want.dtype.kind in "fc"), name
            assert v.attrs["units"] == f[name].attrs["units"] and v.attrs["long_name"], name
            if "codes" in v.attrs:
                codes = {int(k): n for k, n in json.loads(v.attrs["codes"]).items()}
                assert v.attrs["flag_values"].dtype == want.dtype, name
                assert v.attrs["flag_values"].tolist() == sorted(codes), name
                assert v.attrs["flag_meanings"].split() == [codes[c].replace(" ", "_") for c in sorted(codes)], name
                assert set(np.unique(want).tolist()) <= set(codes), name
        return raw, {n: tree[n].dims for n in raw}


def test_the_finished_file_opens_as_a_netcdf_datatree_with_every_array_named_and_described(spec_dict, finished):
    raw, dims = check_netcdf_view(finished)
    spec = SurveySpec.from_dict(spec_dict)
    expected = {d.path for d in layout(spec, spec.model_info)} | {"points/speed", "chunks/complete", "chunks/seconds"}
    assert set(raw) == expected
    # what a user reaches for, by name
    assert dims["points/eigenvalues/free"] == ("design", "speed", "mode_free")
    assert dims["points/eigenvalues/fixed"] == ("design", "speed", "mode_fixed")
    assert dims["designs/stable_intervals/free"] == ("design", "interval", "interval_end")
    assert dims["designs/boundaries/fixed/kind"] == ("design", "boundary")
    assert dims["points/gains/free/tau/curvature"] == ("design", "speed")
    with xr.open_datatree(finished, engine="h5netcdf") as tree:
        assert tree["points/eigenvalues/free"].dtype == np.complex128
        assert tree["points/gains/free/tau/steer"].attrs["units"] == "rad/(N m)"  # UDUNITS: not (rad/N) m
        np.testing.assert_array_equal(tree["points/class/free"]["speed"].values, raw["points/speed"])
        assert tree["points/class"].attrs == {} and tree["points/speed"].attrs["units"] == "m/s"


def test_flag_meanings_are_cf_words():
    assert flag_meanings({-2: "not computed", 0: "stable", -1: "invalid"}) == "not_computed invalid stable"


def test_open_survey_xarray_is_lazy_and_equals_the_numpy_arrays(finished):
    r = open_survey(finished)
    with open_survey(finished, xarray=True) as tree:
        assert isinstance(tree, xr.DataTree)
        assert not tree["points/eigenvalues/free"].variable._in_memory  # nothing read until used
        for group, arrays in (("designs", r.designs), ("points", r.points)):

            def walk(prefix, d):
                for k, v in d.items():
                    if isinstance(v, dict):
                        walk(f"{prefix}/{k}", v)
                    else:
                        got = tree[f"{prefix}/{k}"].values
                        assert got.dtype == v.dtype and np.array_equal(got, v, equal_nan=v.dtype.kind in "fc")

            walk(group, arrays)
        # the in-memory view from the NumPy arrays is the same tree (less the chunk wall times)
        lazy = tree.copy()
        del lazy["chunks"]["seconds"]
        mem = r.to_xarray()
        xr.testing.assert_equal(mem, lazy)
        for node in lazy.subtree:
            for k, v in node.variables.items():
                assert mem[node.path][k].attrs.keys() == v.attrs.keys(), (node.path, k)


def test_every_axis_is_attached_to_a_scale_of_its_own_file(spec_dict, finished):
    """The finished file is rebuilt, not copied: DIMENSION_LIST references point at its scales."""
    spec = SurveySpec.from_dict(spec_dict)
    where = {d.name: "/" + d.h5path for d in dimensions(spec, spec.model_info)}
    with h5py.File(finished, "r") as f:
        assert f["points/class/free"].compression == "gzip"
        for name in h5_datasets(finished):
            ds = f[name]
            for axis, dim in enumerate(dims_of(name, ds.ndim)):
                if name == "points/speed":
                    assert h5py.h5ds.is_scale(ds.id)
                    continue
                assert len(ds.dims[axis]) == 1, (name, axis)
                scale = ds.dims[axis][0]
                assert scale.name == where[dim] and scale.file == f, (name, axis)
                assert h5py.h5ds.is_attached(ds.id, scale.id, axis), (name, axis)
                assert scale.shape[0] == ds.shape[axis]
        assert f["design"].id.get_storage_size() == 0  # dimensions without data take no space


def test_the_running_file_is_netcdf_too_and_chunk_writes_never_grow_it(spec_dict, staged):
    path, sizes = staged
    with h5py.File(path, "r") as f:
        assert f.attrs["stage"] == "running" and 1 <= f["chunks/complete"][()].sum() < 4
        assert f["points/class/free"].chunks is None  # contiguous, allocated at creation
    raw, _ = check_netcdf_view(path)
    assert (raw["points/class/free"] == -2).any()  # rows of chunks not computed: fill values
    assert len(set(sizes)) == 1 and os.path.getsize(path) == sizes[0]  # no allocation after creation
    # resume and finalise the same file: still netCDF
    run_survey(SurveySpec.from_dict(spec_dict), path, resume=True, progress=False)
    check_netcdf_view(path)


def _with_schema_version(src, dst, version):
    dst.write_bytes(src.read_bytes())
    with h5py.File(dst, "r+") as f:
        f.attrs["schema_version"] = version
    return dst


AGAIN = "run the survey again with this jaxmoto"


@pytest.mark.parametrize(("version", "what"), [(1, AGAIN), (4, AGAIN), (7, "upgrade jaxmoto")])
def test_a_file_of_a_schema_not_read_is_a_one_line_error_naming_both_versions(finished, tmp_path, version, what):
    # Nothing before schema 5 was released: no reader for schemas 1-4 is kept.
    old = _with_schema_version(finished, tmp_path / f"v{version}.h5", version)
    for xarray in (False, True):
        with pytest.raises(NotASurveyFile) as err:
            open_survey(old, xarray=xarray)
        msg = str(err.value)
        assert msg == f"{old} has schema version {version}; jaxmoto {jaxmoto.__version__} reads schema 5 to 6: {what}"


def test_a_schema_5_file_opens_as_the_current_layout(finished, tmp_path):
    # Schema 6 changed what /designs/boundaries counts, not the layout: 5 is read as it is.
    old = _with_schema_version(finished, tmp_path / "v5.h5", 5)
    np.testing.assert_array_equal(
        open_survey(old).points["class"]["free"], open_survey(finished).points["class"]["free"]
    )
    with open_survey(old, xarray=True) as tree:
        assert tree["designs/critical_speed/fixed"].dims == ("design",)


def test_netcdf_c_opens_it(finished):
    netCDF4 = pytest.importorskip("netCDF4")
    with netCDF4.Dataset(finished, auto_complex=True) as nc:
        assert nc.Conventions.startswith("CF-")
        assert {k: len(d) for k, d in nc.dimensions.items()} == {
            "design": 12, "interval": 5, "interval_end": 2, "boundary": 8, "mode_fixed": 4, "mode_free": 6, "chunk": 4,
        }  # fmt: skip
        assert len(nc["points"].dimensions["speed"]) == 8
        ev = nc["points/eigenvalues"].variables["free"]
        assert ev.dimensions == ("design", "speed", "mode_free")
        ev.set_auto_mask(False)
        np.testing.assert_array_equal(ev[:], open_survey(finished).points["eigenvalues"]["free"])
        cls = nc["points/class"].variables["free"]
        assert cls.flag_meanings.split()[0] == "not_computed" and cls.units == "1"


def test_a_whipple_survey_is_netcdf_too(whipple_survey, tmp_path):
    spec = SurveySpec.from_dict(whipple_survey())  # test_survey's: one kernel, in the session's cache
    path = run_survey(spec, tmp_path / "w.h5", progress=False)
    _, dims = check_netcdf_view(path)
    assert dims["points/eigenvalues/free"] == ("design", "speed", "mode_free")
    assert dims["designs/critical_speed/weave"] == ("design",) and "designs/strategy_case" not in dims
