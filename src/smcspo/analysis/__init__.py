"""Analysis of runs: metrics, normalisation (eq. 49-50), figures."""
