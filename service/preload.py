"""What the supervisor imports once, before it forks the zygote its children come from.

Children are forked from the zygote, so these modules' code and data pages are shared by every
process (the supervisor's included) instead of repeated in each (about 400 MB less for the default pipeline, whose processes
would otherwise each import numpy, OpenCV, Zenoh...). The registry's kinds are found here too:
every driver and worker module, imported once for all.
"""

import cv2  # noqa: F401
import msgpack  # noqa: F401
import numpy  # noqa: F401
import pydantic  # noqa: F401
import scipy.fft  # noqa: F401
import scipy.ndimage  # noqa: F401
import scipy.optimize  # noqa: F401
import zenoh  # noqa: F401

import drivers.sim.frames  # noqa: F401
import drivers.sim.render  # noqa: F401
import schemas  # noqa: F401
import service.fusion.register  # noqa: F401
import service.runtime.runner  # noqa: F401
from service.config import kinds, models

kinds.drivers()
kinds.workers()
models.sensor_list()
