"""Evaluation against ground truth: the simulated scene (sim_run) and labelled datasets."""
