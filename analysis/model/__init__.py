"""The apparatus physics: source-mass gravity, trajectories, phases, magnetic fields."""
