"""Melexis MLX90640 32x24 thermal array on I2C (the Pi header)."""
