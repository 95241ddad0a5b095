"""Test and benchmark support: synthetic scans, simulator scoring (not used at run time)."""
