"""Per-sensor leg centres with error covariances from LaserScan (Duong & Suh 2021, section III-A/B): noise model, known-radius GLS circle estimator, clustering, left/right classification."""
