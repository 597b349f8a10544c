"""locbench method `scr`: LiDAR scene-coordinate regression (BEV multi-plane 2D CNN predicting
per-cell world xyz + a reliability, then confidence-weighted RANSAC + Kabsch). The model code
lives in this plugin package (bev, model, ransac, train); importing the package imports no torch."""
