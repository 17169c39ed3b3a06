"""Fusion worker: thermal registered onto RGB-D (thermal-rgbd-fusion-human-detection.txt, section III)."""
