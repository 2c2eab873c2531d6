"""Results: the labelled dataset and :class:`~sssph.output.dataset.Result`, atomic
output directories, netCDF, VTK and figures."""
