"""The full-physics phase engine of the simulated rig (``--sim-set engine=full``), written
apart from the analysis model so that the two check each other (docs/fullsim.md)."""
