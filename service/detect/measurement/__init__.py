"""Measuring each detection: range, place, temperature, bearing, motion, and who the radar sees."""
