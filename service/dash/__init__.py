"""Live web dashboard: people table, top-down map, fused image, radar view, health, several robots."""
