"""Fusion of leg observations from N LiDARs into leg trajectories with the eighth-order spline smoother, foot contacts and gait parameters (Duong & Suh 2021, section III-D/E)."""
