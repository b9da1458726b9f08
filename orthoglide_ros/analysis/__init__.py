"""Offline analysis of a recorded run: run data, the checker, the report and plots."""
