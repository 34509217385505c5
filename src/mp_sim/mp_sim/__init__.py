"""Marco Polo simulator: the ground truth of the system, its clock and its recordings."""
