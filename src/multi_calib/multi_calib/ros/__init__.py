"""The live calibration node."""
