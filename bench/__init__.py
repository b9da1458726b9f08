"""Benchmarks of orthoglide_ros (not tests): each prints a table with a same-run baseline ratio."""
