"""Marco Polo tracker: see the package description."""
