"""Datasets: the registry of names and settings, frame selection, building and expansion (rules/datasets.smk)."""
