"""Test and benchmark support: truth scoring, synthetic observations, reference spline (not used at run time)."""
