"""Foxglove: the live system over foxglove-sdk's WebSocket server, and recordings as Foxglove MCAP."""
