"""The facts the InfiRay driver relies on (docs/HARDWARE.md, "InfiRay P2 Pro / Topdon TC001", with
where each was read): the camera's USB ids and the layout of its 256x384 YUYV frame, whose upper
half is the camera's own picture and whose lower half carries the temperatures."""

from __future__ import annotations

# The P2 Pro and the TC001 enumerate with the id of their Realtek UVC bridge, which other
# cameras (some laptops' webcams) share: the driver checks the frame's layout, not only the id.
VENDOR_ID, PRODUCT_ID = 0x0BDA, 0x5830
FORMAT = "YUYV"
SIZE = (256, 192)  # the temperatures' (w, h)
FRAME_SIZE = (256, 384)  # what the camera streams in its radiometric mode: picture over temperatures
FRAME_BYTES = FRAME_SIZE[0] * FRAME_SIZE[1] * 2
RATE_HZ = 25.0
KELVIN_PER_COUNT = 1 / 64  # the lower half: little-endian uint16 in 1/64 K
