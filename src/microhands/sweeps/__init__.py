"""Sweeps and Monte Carlo runs on Dask: a grid of scenario variants × seeds, one task each.

:mod:`~microhands.sweeps.spec` reads and checks a sweep file, :mod:`~microhands.sweeps.task` is
what runs in a worker, :mod:`~microhands.sweeps.engine` drives a Dask cluster (local or remote)
and keeps the finished tasks on disk, :mod:`~microhands.sweeps.results` turns them into one
xarray Dataset and a report. docs/sweeps.md is the user's guide.
"""
