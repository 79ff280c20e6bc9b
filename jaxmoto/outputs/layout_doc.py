"""The survey file's layout as Markdown, generated from :mod:`jaxmoto.outputs.schema`.

The schema owns every dataset name, shape, type, unit, meaning and code table; the documentation
shows them through this module, so the tables in ``docs/file-format.md`` and ``README.md`` cannot
drift from the files jaxmoto writes.  They sit between marker comments; regenerate them with::

    python -m jaxmoto.outputs.layout_doc           # rewrite the marked blocks
    python -m jaxmoto.outputs.layout_doc --check   # exit 1 if a block differs (what the tests check)

Run it from the repository root (it edits files of the source tree, not of the package).
"""

from __future__ import annotations

import sys
from pathlib import Path

from . import schema

__all__ = ["BLOCKS", "code_tables", "dimension_table", "generated_blocks", "layout_table", "representative_specs"]

#: The command that regenerates the marked blocks (named in each marker and in the tests' message).
COMMAND = "python -m jaxmoto.outputs.layout_doc"

#: The survey each built-in model's table is generated for: every optional output stored, two
#: varied parameters, so that every kind of dataset appears once.
_REPRESENTATIVE = {
    "yeh_chen_1990": {
        "parameters": {"eps": {"min": 0.35, "max": 0.6}, "t": {"min": 0.04, "max": 0.12}},
        "store": {"eigenvalues": True, "gains": True, "gradients": ["critical_speed/fixed", "stable_width/free"]},
    },
    "whipple_meijaard_2007": {
        "parameters": {"c": {"min": 0.04, "max": 0.12}, "lam": {"min": 0.2, "max": 0.5}},
        "store": {"eigenvalues": True, "gradients": ["critical_speed/weave"]},
    },
}

# Code tables of the schema, by the name a reader finds them under (a model's own, like Yeh & Chen's
# strategy case, are short enough to be written into its row; longer ones are shown once,
# below the datasets, and named in the dataset's row).
_CODE_TABLES = {
    "VALIDITY_CODES": schema.VALIDITY_CODES,
    "CLASS_CODES": schema.CLASS_CODES,
    "KIND_CODES": schema.KIND_CODES,
    "DIRECTION_CODES": schema.DIRECTION_CODES,
    "CHUNK_CODES": schema.CHUNK_CODES,
}
_INLINE_CODES = 7  # at most this many codes are written into the row itself


def representative_specs() -> dict:
    """``{model name: SurveySpec}``: the survey each built-in model's table is generated for."""
    from ..survey.spec import SurveySpec

    common = {"speeds": {"start": 1.0, "stop": 40.0, "count": 200}, "sampling": {"method": "sobol", "count": 1024}}
    return {
        name: SurveySpec.from_dict({"name": f"{name}_layout", "model": name, **common, **extra})
        for name, extra in _REPRESENTATIVE.items()
    }


def _codes(codes: dict | None) -> str:
    if codes is None:
        return ""
    for name, table in _CODE_TABLES.items():
        if len(codes) > _INLINE_CODES and table.items() <= codes.items():
            extra = ", ".join(f"{k} {v}" for k, v in sorted(codes.items()) if k not in table)
            return f"`{name}`" + (f"; {extra}" if extra else "")
    return ", ".join(f"{k} {v}" for k, v in sorted(codes.items()))


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")


def _rows(datasets, parameter_paths) -> list[str]:
    rows, parameters_done = [], False
    for d in datasets:
        shape = f"({', '.join(d.dims)})"
        if d.path in parameter_paths:
            # One row for the model's parameters: their units and meanings are the model's
            # parameter table (jaxmoto.yeh_chen.PARAMETERS, jaxmoto.whipple.PARAMETERS), not the file's.
            if not parameters_done:
                names = " ".join(p.rpartition("/")[2] for p in parameter_paths)
                rows.append(
                    f"| `designs/<parameter>` | {shape} | {d.dtype} | the parameter's | "
                    f"every parameter, fixed ones too: {names} | |"
                )
                parameters_done = True
            continue
        rows.append(
            f"| `{d.path}` | {shape} | {d.dtype} | {_cell(d.units)} | {_cell(d.meaning)} | {_cell(_codes(d.codes))} |"
        )
    return rows


def layout_table(spec, model, *, prefix: str = "") -> str:
    """The datasets of a survey file as a Markdown table.

    Parameters
    ----------
    spec : jaxmoto.SurveySpec
        The survey whose file is described (what it stores decides the optional datasets).
    model : jaxmoto.LinearModel
        Its model (``spec.model_info``).
    prefix : str
        Only the datasets whose path starts with it (``"designs/"``: the per-design part).

    Returns
    -------
    str
        One row per dataset of :func:`~jaxmoto.outputs.schema.layout` and
        :func:`~jaxmoto.outputs.schema.side_datasets`, in creation order; the model's parameters
        share one row.  Shapes are named dimensions (:func:`dimension_table`).
    """
    datasets = [d for d in schema.layout(spec, model) + schema.side_datasets(spec) if d.path.startswith(prefix)]
    parameter_paths = [schema.paths.parameter(i.name) for i in model.parameter_info]
    head = ["| path | shape (dimensions) | type | units | meaning | codes |", "|---|---|---|---|---|---|"]
    return "\n".join(head + _rows(datasets, parameter_paths)) + "\n"


def dimension_table(spec, model) -> str:
    """The netCDF dimensions of a survey file as a Markdown table.

    Parameters
    ----------
    spec : jaxmoto.SurveySpec
        The survey (its designs, speeds and chunks size three of the dimensions).
    model : jaxmoto.LinearModel
        Its model (its states size the ``mode_<control>`` dimensions).

    Returns
    -------
    str
        One row per :func:`~jaxmoto.outputs.schema.dimensions` entry, with its size in ``spec``.
    """
    head = ["| dimension | size here | meaning | coordinate variable |", "|---|---|---|---|"]
    rows = [
        f"| `{d.name}` | {d.size} | {_cell(d.meaning)} | {f'`{d.path}`' if d.path else ''} |"
        for d in schema.dimensions(spec, model)
    ]
    return "\n".join(head + rows) + "\n"


def code_tables() -> str:
    """The schema's code tables too long for a dataset's row, as Markdown tables (code, name)."""
    out = []
    for name, table in _CODE_TABLES.items():
        if len(table) > _INLINE_CODES:
            out += [f"`{name}`:", "", "| code | name |", "|---|---|"]
            out += [f"| {k} | {v} |" for k, v in sorted(table.items())] + [""]
    return "\n".join(out)


def _file_format_block() -> str:
    from ..survey.registry import get_model

    parts = [f"Schema version {schema.SCHEMA_VERSION} (the root attribute `schema_version`).", ""]
    for name, spec in representative_specs().items():
        model = get_model(name)
        varied = ", ".join(spec.varied)
        stored = ", ".join(k for k in ("eigenvalues", "gains") if getattr(spec.store, k)) or "nothing optional"
        parts += [
            f"### `{name}`",
            "",
            f"For a survey of {spec.n_designs} designs at {spec.speeds.count} speeds, varying {varied}, "
            f"storing {stored} and the gradients of {', '.join(spec.store.gradients)}:",
            "",
            layout_table(spec, model),
            "Dimensions:",
            "",
            dimension_table(spec, model),
        ]
    sensitivity = schema.sensitivity_datasets("<quantity>", 2)
    parts += [
        "### Sobol indices (optional)",
        "",
        "Written into a finished file by `python -m jaxmoto sensitivity`, one group per quantity:",
        "",
        "| path | shape (dimensions) | type | units | meaning |",
        "|---|---|---|---|---|",
    ]
    parts += [
        f"| `{d.path}` | ({', '.join(d.dims)}) | {d.dtype} | {d.units} | {_cell(d.meaning)} |" for d in sensitivity
    ]
    parts += ["", "### Code tables", "", code_tables()]
    return "\n".join(parts)


def _readme_block() -> str:
    from ..survey.registry import get_model

    spec = representative_specs()["yeh_chen_1990"]
    return layout_table(spec, get_model("yeh_chen_1990"), prefix="designs/")


#: ``{file: (block name, generator)}``: the marked blocks of the source tree and what fills them.
BLOCKS = {
    "docs/file-format.md": ("layout", _file_format_block),
    "README.md": ("per-design layout", _readme_block),
}


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- begin generated {name}: {COMMAND} -->\n", f"<!-- end generated {name} -->\n"


def generated_blocks(root: Path | str = ".") -> dict[str, tuple[str, str]]:
    """``{file: (text between its markers, what the generator writes there)}`` for every file of
    :data:`BLOCKS`.

    Parameters
    ----------
    root : pathlib.Path or str
        The repository root.

    Returns
    -------
    dict
        Equal pairs mean the file is up to date.
    """
    out = {}
    for rel, (name, make) in BLOCKS.items():
        text = (Path(root) / rel).read_text()
        begin, end = _markers(name)
        if begin not in text or end not in text:
            raise ValueError(f"{rel}: no {begin.strip()} ... {end.strip()} block")
        shown = text.split(begin, 1)[1].split(end, 1)[0]
        out[rel] = (shown, "\n" + make().strip("\n") + "\n\n")
    return out


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or with ``--check`` compare) the generated blocks under the current directory.

    Parameters
    ----------
    argv : list of str, optional
        ``["--check"]`` or nothing (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0, or 1 if ``--check`` found a block that differs.
    """
    argv = sys.argv[1:] if argv is None else argv
    stale = []
    for rel, (shown, wanted) in generated_blocks().items():
        if shown == wanted:
            continue
        stale.append(rel)
        if "--check" not in argv:
            name = BLOCKS[rel][0]
            begin, end = _markers(name)
            path = Path(rel)
            head, rest = path.read_text().split(begin, 1)
            path.write_text(head + begin + wanted + end + rest.split(end, 1)[1])
    if stale:
        print(("out of date: " if "--check" in argv else "rewrote: ") + ", ".join(stale))
    return 1 if stale and "--check" in argv else 0


if __name__ == "__main__":
    from .._checks import configure_jax

    configure_jax("off")  # an entry point: float64 (the specs are validated), no compilation cache
    raise SystemExit(main())
