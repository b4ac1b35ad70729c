"""Falsification: search spaces, batched systems, and falsifiers that minimise robustness."""
