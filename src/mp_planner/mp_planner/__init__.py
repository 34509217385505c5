"""Marco Polo planner: see the package description."""
