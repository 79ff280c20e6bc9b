"""Deprecated: survey files are read by :mod:`jaxmoto.outputs.reader` (``jaxmoto.open_survey``)
and written by :mod:`jaxmoto.outputs.hdf5`; their layout is :mod:`jaxmoto.outputs.schema`."""

import warnings

from .outputs.reader import SurveyResult, open_survey
from .outputs.schema import SCHEMA_VERSION

__all__ = ["SCHEMA_VERSION", "SurveyResult", "open_survey"]

warnings.warn("jaxmoto.store moved to jaxmoto.outputs (reader, hdf5, schema)", DeprecationWarning, stacklevel=2)
