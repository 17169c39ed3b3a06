"""InfiRay P2 Pro / Topdon TC001 (USB UVC, 256x192 radiometric)."""
