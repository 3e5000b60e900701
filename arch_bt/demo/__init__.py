"""Demonstrations for the learned arbiter: the decision encoding (:mod:`.schema`), the recorder
that hooks into an episode (:mod:`.recorder`) and the HDF5 files (:mod:`.hdf5`)."""
