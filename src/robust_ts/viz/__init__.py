"""Pictures of a run: matplotlib figures (:mod:`robust_ts.viz.plots`)."""
