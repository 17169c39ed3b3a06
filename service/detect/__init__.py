"""Detection worker: people with distance, temperature, speed and direction."""
