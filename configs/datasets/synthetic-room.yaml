# The simulated room (indoor, vReLoc-like): 18 sequences in a 5 m x 4 m room.
# `dataset_options` are RoomParams overrides (locbench/sim/room.py).
dataset: synthetic-room
size: default            # quick: 18 x 16 scans, 600 azimuth steps
dataset_options: {}      # e.g. {frames_per_sequence: 200, range_noise_m: 0.02}
splits: {}               # default: map seq-03,12,15,16; validation seq-13; query seq-05,06,07,14
