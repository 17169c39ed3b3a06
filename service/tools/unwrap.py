"""``fusewatch unwrap IMAGE -o PANORAMA.png``: set up a mirror camera. Unwraps one image as the
terrain worker would, with the mirror given (a calibration file, or the circle) or found in the
image, and prints the [workers.terrain.*_omni] lines that reproduce it."""

from __future__ import annotations

import argparse

import cv2

from service.errors import FusewatchError


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give two numbers, col,row") from None
    return a, b


def cmd_unwrap(args: argparse.Namespace) -> int:
    from service.config.workers import OmniCamera
    from service.terrain.analyze import omni_panorama
    from service.terrain.panorama import find_mirror

    image = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if image is None:
        raise FusewatchError(f"{args.image}: not an image OpenCV can read")
    cam = OmniCamera(model=args.model, offset_px=args.offset or (0.0, 0.0), centre_px=args.centre, inner_px=args.inner,
                     outer_px=args.outer, horizon_px=args.horizon, bearing0_deg=args.bearing0)
    if cam.centre_px is None or cam.outer_px is None:  # what the worker would find: found here, and printed
        found = find_mirror(image)
        if found is not None:
            (x, y), r = found
            print(f"mirror found: centre ({x:.1f}, {y:.1f}), outer radius {r:.1f} px")
            cam = cam.model_copy(update={"centre_px": cam.centre_px or (round(x, 1), round(y, 1)),
                                         "outer_px": cam.outer_px or round(r, 1)})
    pano = omni_panorama(cam, image, args.rows, args.cols, "omni")
    cv2.imwrite(args.output, pano.unwrap(image))
    el = pano.elevation_rad
    print(f"wrote {args.output}: {args.cols}x{args.rows}, elevation {el[0] * 57.2958:.1f} to {el[-1] * 57.2958:.1f} deg")
    print("\n[workers.terrain.color_omni]   # or thermal_omni")
    for name, value in cam.model_dump(exclude_none=True).items():
        if name == "offset_px" and value == (0.0, 0.0):
            continue
        print(f"{name} = {list(value) if isinstance(value, tuple) else repr(value)}".replace("'", '"'))
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    u = sub.add_parser("unwrap", help="unwrap a mirror camera's image into a panorama (set up an omni camera)")
    u.add_argument("image")
    u.add_argument("-o", "--output", required=True, help="the panorama PNG")
    u.add_argument("--model", help="OCamCalib calib_results.txt / YAML, or Mei YAML")
    u.add_argument("--offset", type=_pair, help="col,row of the calibrated crop's corner in the image")
    u.add_argument("--centre", type=_pair, help="col,row of the mirror centre (else found)")
    u.add_argument("--inner", type=float, help="inner radius px")
    u.add_argument("--outer", type=float, help="outer radius px (else found)")
    u.add_argument("--horizon", type=float, help="radius of the horizon circle px")
    u.add_argument("--bearing0", type=float, default=0.0, help="bearing of column 0, deg")
    u.add_argument("--rows", type=int, default=181)
    u.add_argument("--cols", type=int, default=1760)
    u.set_defaults(func=cmd_unwrap)
