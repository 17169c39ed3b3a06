"""``fusewatch export``: a labelled data set for training a detector on fused images, as both
papers did (0.94 F1 after training, against 0.80 pretrained), from the simulator or from a
recording with truth: images in any unified form, person boxes in COCO JSON or VOC XML, and a
split into train/validation/test by time (contiguous stretches, so that near-identical
neighbouring frames do not land on both sides).

The forms: the 26 thermal/RGB-D ones (``--form gray:0.3`` and kin, from the default simulated
scene or any rig's fused frames), and the ToF paper's 3-channel image (``--form tof-radar``:
depth, amplitude, the radar image) from the tof-radar rig's early fusion, its boxes those of the
ToF image.

The VOC layout is the one ``fusewatch eval`` reads: <split>/Annotations/NAME.xml and
<split>/visible/NAME.jpg (the unified image).
"""

from __future__ import annotations

import argparse
import json
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from schemas import FusedFrame, SimTruth
from service.arguments import add_source_args
from service.config.forms import parse_form
from service.errors import FusewatchError
from service.fusion.unified import unify
from service.tof_radar.radar_image import FORM as TOF_FORM

SPLITS = ("train", "val", "test")
TOF_RIG = Path(__file__).resolve().parents[2] / "deploy" / "rigs" / "tof-radar.toml"
MIN_VISIBLE = 0.3  # less of a person than this in view is not labelled; below 0.5 they are "difficult"


def sim_frames(seed: int, scenario: str, seconds: float, every: int, form: str) -> Iterator[tuple[str, FusedFrame, SimTruth]]:
    from service.config import SimScene
    from service.evaluate.sim_run import SimChain

    chain = SimChain(SimScene(seed=seed, scenario=scenario), form=form)  # type: ignore[arg-type]
    for k, step in enumerate(chain.frames(int(seconds * chain.rgb_hz))):
        if k % every == 0:
            yield f"sim{seed}_{k:06d}", step.fused, step.truth


def rig_frames(rig: Path, seed: int, seconds: float, every: int) -> Iterator[tuple[str, FusedFrame, SimTruth]]:
    """Every EVERYth fused frame of a rig's steps on one simulated clock, with its truth."""
    from service.config import load_config
    from service.evaluate.rig_run import simulated
    from service.runtime.graph_run import GraphRun

    truths: dict[int, SimTruth] = {}
    kept: list[tuple[int, FusedFrame]] = []
    seen = 0
    for _, body, stamp in GraphRun(simulated(load_config(rig), seed)).messages(seconds):
        if isinstance(body, SimTruth):
            truths[stamp] = body
        elif isinstance(body, FusedFrame):
            if seen % every == 0:
                kept.append((stamp, body))
            seen += 1
    if not kept:
        raise FusewatchError(f"{rig}: its steps publish no fused frames to export")
    for i, (stamp, frame) in enumerate(kept):
        if stamp in truths:
            yield f"{rig.stem}{seed}_{i:06d}", frame, truths[stamp]


def recorded_frames(path: Path, every: int) -> Iterator[tuple[str, FusedFrame, SimTruth]]:
    """Fused frames of a recording with the truth of the same capture stamp."""
    from schemas import decode
    from service.recording import read_recording

    truths: dict[int, SimTruth] = {}
    frames: list[tuple[int, bytes]] = []
    for rec in read_recording(path):
        if rec.key.endswith("/sim/truth"):
            env = decode(rec.payload, SimTruth)
            truths[env.header.stamp_ns] = env.body
        elif "/fused/" in rec.key:
            frames.append((decode(rec.payload, FusedFrame).header.stamp_ns, rec.payload))
    if not frames:
        raise FusewatchError(f"{path}: no fused frames: record fused/** and sim/truth")
    for i, (stamp, payload) in enumerate(frames[::every]):
        if stamp in truths:
            yield f"{path.stem}_{i:06d}", decode(payload, FusedFrame).body, truths[stamp]


def view_of(frame: FusedFrame) -> str:
    """The image of the truth's boxes a fused frame is: the ToF camera's, else the RGB-D's."""
    return "tof" if frame.unified_form == TOF_FORM else "rgbd"


def labels(truth: SimTruth, view: str = "rgbd") -> list[tuple[tuple[float, float, float, float], bool]]:
    """(box xywh, difficult) of every person seen enough in VIEW."""
    return [(g.boxes[view], g.visible_fraction < 0.5) for g in truth.people
            if g.visible and view in g.boxes and g.visible_fraction >= MIN_VISIBLE]


def image_of(frame: FusedFrame, form: str) -> np.ndarray:
    img: np.ndarray | None = frame.unified
    if form != frame.unified_form or img is None:
        if form == TOF_FORM:
            raise FusewatchError(f"form {form!r}: the frames are {frame.unified_form or 'thermal/RGB-D'} ones, not the "
                                 "tof-radar rig's early fusion")
        f = parse_form(form)
        if f.uses_thermal and frame.thermal_c is None:  # blended with a blank thermal image, it would say nothing true
            others = "rgb, depth" + (f" or {TOF_FORM}" if frame.unified_form == TOF_FORM else "")
            raise FusewatchError(f"form {form!r} blends in thermal, and the frames have no thermal image "
                                 f"({frame.unified_form or 'uncalibrated'}): use {others}")
        img = unify(f, frame.color, frame.thermal_c, frame.depth_m)
    if img is None:
        raise FusewatchError(f"form {form!r} gives no image for this frame (no thermal?)")
    return img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def voc_xml(name: str, size: tuple[int, int], boxes: list[tuple[tuple[float, float, float, float], bool]]) -> bytes:
    root = ET.Element("annotation")
    ET.SubElement(root, "filename").text = f"{name}.jpg"
    s = ET.SubElement(root, "size")
    for tag, n in zip(("width", "height", "depth"), (*size, 3)):
        ET.SubElement(s, tag).text = str(n)
    for (x, y, w, h), difficult in boxes:
        o = ET.SubElement(root, "object")
        ET.SubElement(o, "name").text = "person"
        ET.SubElement(o, "difficult").text = str(int(difficult))
        b = ET.SubElement(o, "bndbox")
        for tag, v in zip(("xmin", "ymin", "xmax", "ymax"), (x, y, x + w, y + h)):
            ET.SubElement(b, tag).text = f"{v:.1f}"
    return ET.tostring(root)


def split_of(i: int, n: int, fractions: tuple[float, float, float]) -> str:
    edge1, edge2 = fractions[0] * n, (fractions[0] + fractions[1]) * n
    return SPLITS[0] if i < edge1 else SPLITS[1] if i < edge2 else SPLITS[2]


def export(frames: list[tuple[str, FusedFrame, SimTruth]], out: Path, form: str, fmt: str,
           fractions: tuple[float, float, float]) -> dict[str, int]:
    counts = dict.fromkeys(SPLITS, 0)
    coco: dict[str, dict[str, list[dict[str, object]]]] = {
        s: {"images": [], "annotations": [], "categories": [{"id": 1, "name": "person"}]} for s in SPLITS}
    for i, (name, frame, truth) in enumerate(frames):
        split = split_of(i, len(frames), fractions)
        img = image_of(frame, form)
        h, w = img.shape[:2]
        boxes = labels(truth, view_of(frame))
        counts[split] += 1
        if fmt == "voc":
            d = out / split
            (d / "Annotations").mkdir(parents=True, exist_ok=True)
            (d / "visible").mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(d / "visible" / f"{name}.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
            (d / "Annotations" / f"{name}.xml").write_bytes(voc_xml(name, (w, h), boxes))
        else:
            d = out / split / "images"
            d.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(d / f"{name}.png"), img)
            image_id = len(coco[split]["images"]) + 1
            coco[split]["images"].append({"id": image_id, "file_name": f"{split}/images/{name}.png", "width": w, "height": h})
            for (x, y, bw, bh), difficult in boxes:
                coco[split]["annotations"].append({
                    "id": len(coco[split]["annotations"]) + 1, "image_id": image_id, "category_id": 1,
                    "bbox": [round(x, 2), round(y, 2), round(bw, 2), round(bh, 2)], "area": round(bw * bh, 2),
                    "iscrowd": 0, "ignore": int(difficult)})
    if fmt == "coco":
        (out / "annotations").mkdir(parents=True, exist_ok=True)
        for s in SPLITS:
            (out / "annotations" / f"instances_{s}.json").write_text(json.dumps(coco[s]))
    return counts


def cmd_export_ros2(args: argparse.Namespace) -> int:
    """``--ros2 OUT RECORDING``: a recording as a rosbag2 (MCAP), with the configuration's frames."""
    from service.config import load_config
    from service.ros2.bag import export_recording

    out, src = (Path(p) for p in args.ros2)
    if not src.is_file():
        raise FusewatchError(f"{src}: no such recording")
    counts = export_recording(src, out, load_config(args.config))
    print(f"wrote {sum(counts.values())} ROS 2 messages on {len(counts)} topics to {out}/ (rosbag2, MCAP): "
          + ", ".join(f"{t} {n}" for t, n in sorted(counts.items())), file=sys.stderr)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    if args.ros2:
        return cmd_export_ros2(args)
    if not args.out:
        raise FusewatchError("give --out DIR (a data set), or --ros2 OUT RECORDING.mcap (a rosbag2)")
    fractions = tuple(float(v) for v in args.split.split(","))
    if len(fractions) != 3 or abs(sum(fractions) - 1.0) > 1e-6 or min(fractions) < 0:
        raise FusewatchError(f"--split {args.split!r}: three fractions that add up to 1, e.g. 0.8,0.1,0.1")
    if args.form != TOF_FORM:
        parse_form(args.form)  # a bad form is one line before any work
    rig = args.rig or (str(TOF_RIG) if args.form == TOF_FORM else None)
    if args.recording:
        frames = list(recorded_frames(Path(args.recording), args.every))
    elif rig is not None:
        frames = list(rig_frames(Path(rig), args.seed, args.seconds, args.every))
    else:
        frames = list(sim_frames(args.seed, args.scenario, args.seconds, args.every, args.form))
    counts = export(frames, Path(args.out), args.form, args.format, (fractions[0], fractions[1], fractions[2]))
    print(f"wrote {sum(counts.values())} images ({', '.join(f'{k} {v}' for k, v in counts.items())}) "
          f"in {args.format} under {args.out}", file=sys.stderr)
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("export", help="a labelled data set (COCO or VOC) of unified images, for training a detector")
    add_source_args(p, "the simulated scene (the default)", "fused/** and sim/truth of a recording")
    p.add_argument("--out", "-o", help="the data set's folder")
    p.add_argument("--ros2", nargs=2, metavar=("OUT", "RECORDING.mcap"),
                   help="instead: RECORDING (`fusewatch record`) as a rosbag2 folder OUT (MCAP) for ros2 bag play and Foxglove")
    p.add_argument("--config", help="with --ros2: the configuration whose frames and topic names to use")
    p.add_argument("--format", choices=("coco", "voc"), default="coco")
    p.add_argument("--form", default="gray:0.3", help="unified form (gray:0.3, color:0.5, rgbdt, ...; tof-radar: the "
                                                       "ToF paper's depth, amplitude and radar image)")
    p.add_argument("--rig", metavar="FILE", help="with --sim: the fused frames of this rig's steps on one simulated clock "
                                                 f"(default with --form {TOF_FORM}: deploy/rigs/tof-radar.toml)")
    p.add_argument("--seconds", type=float, default=60.0, help="simulated seconds")
    p.add_argument("--every", type=int, default=3, help="every Nth frame (neighbours are near duplicates)")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--scenario", default="default")
    p.add_argument("--split", default="0.8,0.1,0.1", help="train,val,test fractions, by time")
    p.set_defaults(func=cmd_export)
