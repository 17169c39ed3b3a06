"""Following people over time: the tracker, its Kalman filters, the history queries read."""
