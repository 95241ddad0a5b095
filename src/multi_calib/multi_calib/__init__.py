"""Cylinder calibration of N 2D LiDARs (Duong & Suh 2021, section III-C): joint GLS over all cylinder positions and extrinsics, live node and offline tool."""
