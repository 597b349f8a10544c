"""Sanity baselines shipped with locbench (the floor of every table)."""
