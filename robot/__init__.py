"""Robot description, kinematics, simulated Sport Stacking task and trajectory analysis."""
