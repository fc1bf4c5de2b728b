"""Parameter sweeps: the sweep spec (a YAML grid over a scenario), the runs through Dask, and
the results file they write."""
