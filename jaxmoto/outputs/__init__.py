"""What a survey produces: the file schema (:mod:`~jaxmoto.outputs.schema`, the one owner of
dataset names, code tables and limits), HDF5 writing and reading (:mod:`~jaxmoto.outputs.hdf5`,
:mod:`~jaxmoto.outputs.reader`, :mod:`~jaxmoto.outputs.space`), the ``inspect`` summary, the rerun
stream (:mod:`~jaxmoto.outputs.rerun` over the NumPy tallies of :mod:`~jaxmoto.outputs.tally`,
:mod:`~jaxmoto.outputs.viewer`), global sensitivities (Sobol indices with SALib,
:mod:`~jaxmoto.outputs.sobol`), figures (the paper's, :mod:`~jaxmoto.outputs.paper_figures`;
a survey's, :mod:`~jaxmoto.outputs.survey_figures`; Sobol indices,
:mod:`~jaxmoto.outputs.sensitivity_figures`) and their one palette
(:mod:`~jaxmoto.outputs.palette`).  Nothing is imported here: h5py, rerun and matplotlib load
only with the module that needs them.
"""
