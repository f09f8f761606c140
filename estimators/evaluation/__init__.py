"""Scoring protocols and their files: leave-one-out and annotated-stream scoring, response time, tables, plots."""
