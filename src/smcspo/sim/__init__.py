"""Simulation: numeric parameters, the physical world, the control period, the engine."""
