"""Replicate sweeps: many seeds of many scenarios on a Dask cluster, with intervals.

:mod:`~auvsampler.sweep.plan` lists the runs, :mod:`~auvsampler.sweep.execute` runs them on
Dask, :mod:`~auvsampler.sweep.aggregate` and :mod:`~auvsampler.sweep.figure` summarise a sweep
folder (also one made earlier, without running anything). :mod:`~auvsampler.sweep.fields`
places scenarios in mission areas and :mod:`~auvsampler.sweep.paired` compares methods seed by
seed.
"""
