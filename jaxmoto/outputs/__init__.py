"""What a survey produces: the file schema (:mod:`~jaxmoto.outputs.schema`, the one owner of
dataset names, code tables and limits), HDF5 writing and reading (:mod:`~jaxmoto.outputs.hdf5`,
:mod:`~jaxmoto.outputs.reader`, :mod:`~jaxmoto.outputs.space`), the ``inspect`` summary, the rerun
stream (:mod:`~jaxmoto.outputs.rerun`, :mod:`~jaxmoto.outputs.viewer`) and figures
(:mod:`~jaxmoto.outputs.plots`).  Nothing is imported here: h5py, rerun and matplotlib load
only with the module that needs them.
"""
