"""Radar worker: FMCW ADC cubes to targets (tof-radar-early-fusion-human-tracking.txt, section III-B)."""
