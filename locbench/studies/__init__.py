"""Measurements beyond one run: the map-size scaling study (`locbench scale`)."""
