"""Gradient-based wheel design on top of diffwheel (see the optimisation issue)."""
