"""The thesis' experiments and the project's benchmarks, built on `estimators.evaluation` (never imported by the engine)."""
