"""Sensor drivers, one folder per sensor; each runs as its own process and publishes raw/<sensor>/<id>."""
