"""Test and benchmark support: simulated captures, dense reference solver, accuracy against truth."""
