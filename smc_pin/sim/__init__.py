"""Simulation layer: references, signals, sensors, plants, the simulated loop and its metrics."""
