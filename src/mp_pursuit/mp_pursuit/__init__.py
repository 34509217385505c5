"""Marco Polo pursuit: see the package description."""
