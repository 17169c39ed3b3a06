"""Radar drivers: TI mmWave sensors over their UARTs, and raw ADC cube files."""
