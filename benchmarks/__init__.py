"""The benchmark scripts; ``python -m benchmarks`` runs them all into one report (benchmarks/report.py)."""
