"""Benchmark scripts: each prints one JSON line with ratios against bare MuJoCo measured in the same run.

Run them with ``quadsim bench NAME`` (``make bench`` runs them all).
"""
