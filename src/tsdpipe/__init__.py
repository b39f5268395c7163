"""Pipeline glue for tsd-repro: demonstration sources, the Robomimic HDF5 layout, simulation
environments, dataset builders and reports."""
