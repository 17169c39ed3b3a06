"""FLIR Lepton 2.5 / 3.5 on a PureThermal board (USB UVC)."""
