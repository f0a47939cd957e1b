"""Reports: tables and figures of an experiment's results folder (on top of plotting and experiments)."""
