"""Simulation: plants, the fixed-rate closed loop, batches of runs and run logs."""
