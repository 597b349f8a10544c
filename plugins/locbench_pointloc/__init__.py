"""locbench adapter over the standalone `pointloc` package: methods pointloc (+ ablations),
pointloc-paper, dcp-pointnet and dcp-dgcnn. Importing this package does not import torch."""
