"""Monte Carlo campaigns of both monitors on Dask: false-alarm rates, fault-size sweeps, population spread."""
