# The simulated town (outdoor, Oxford-like): 9 traversals of a ~570 m loop.
# A partial run config (fields of locbench.runner.RunConfig); `dataset_options` are TownParams
# overrides (locbench/sim/town.py), part of the cache key: changing one regenerates the world.
dataset: synthetic-town
size: default            # quick: 9 x ~45 scans of 150 m, 600 azimuth steps (seconds)
dataset_options: {}      # e.g. {azimuth_steps: 900, weather_dropout: 0.4, traversals: 13}
splits: {}               # default: map full1-4, validation full5, query full6-9 (full8, full9 "weather")
