"""Corruption speed against imagecorruptions 1.1.2, one thread, 224 x 224, same images.

    .venv/bin/python bench/corrupt.py [--images 20] [--data DIR] [--rounds 3] [--types a,b]
        [--json PATH]

For every registered corruption that has an imagecorruptions counterpart and every
intensity 1..5, prints ms per image for swarmgen and for the reference, on the same
images (views of DIR's first shard spread over frames and drones if given, else
procedural test images), one OpenCV thread: ``--rounds`` rounds, each timing
swarmgen then the reference over all images (order alternating per round), median
per image; and the ratio reference / swarmgen.  The reference is imagecorruptions'
function on a PIL image; ``mb+sn`` is its motion_blur, cast to uint8, then
shot_noise.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
from benchlib import Report, add_common_args, alternating  # noqa: E402

from swarmgen.corrupt import apply, names  # noqa: E402

REFERENCE = {"mb": "motion_blur", "sn": "shot_noise", "defocus_blur": "defocus_blur",
             "brightness": "brightness", "contrast": "contrast", "gaussian_noise": "gaussian_noise",
             "fog": "fog", "snow": "snow", "jpeg": "jpeg_compression"}


def images(n: int, data: str | None) -> list[np.ndarray]:
    if data:
        from swarmgen.store import load_manifest, read_shard

        m = load_manifest(data)
        rgb = read_shard(m.shard_path(data, 0), modalities=["rgb"]).rgb
        return [rgb.reshape(-1, *rgb.shape[2:])[i] for i in np.linspace(0, rgb.shape[0] * rgb.shape[1] - 1, n).astype(int)]
    yy, xx = np.mgrid[0:224, 0:224]
    out = []
    for k in range(n):
        img = np.stack([(xx * (1 + k / 7)) % 256, (yy + 3 * k) % 256, 128 + 90 * np.sin((xx + k) / 7.0)], -1)
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return out


def reference_fn(name: str):
    import imagecorruptions.corruptions as ic
    from PIL import Image

    if name == "mb+sn":
        return lambda x, s: ic.shot_noise(Image.fromarray(np.uint8(ic.motion_blur(Image.fromarray(x), s))), s)
    fn = getattr(ic, REFERENCE[name])
    return lambda x, s: fn(Image.fromarray(x), s)


def per_image_ms(fn, imgs) -> float:
    t = time.perf_counter()
    for x in imgs:
        fn(x)
    return (time.perf_counter() - t) / len(imgs) * 1000


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--images", type=int, default=20)
    ap.add_argument("--data", default=None, help="a swarmgen dataset to take views from")
    ap.add_argument("--types", default=None, help="comma-separated subset")
    ap.add_argument("--rounds", type=int, default=3)
    add_common_args(ap)
    args = ap.parse_args(argv)
    rep = Report("corrupt", argv)
    cv2.setNumThreads(1)
    np.float_ = np.float64  # imagecorruptions' fog predates NumPy 2
    imgs = images(args.images, args.data)
    todo = args.types.split(",") if args.types else [n for n in names() if n in REFERENCE or n == "mb+sn"]
    rep.print(f"{len(imgs)} images {imgs[0].shape[1]}x{imgs[0].shape[0]} "
              f"({'views of ' + args.data if args.data else 'procedural'}), one thread; ms per image, "
              f"median of {args.rounds} interleaved rounds")
    rows = []
    for name in todo:
        ref = reference_fn(name)
        for level in range(1, 6):
            rng = np.random.default_rng(level)
            np.random.seed(level)
            fns = {"swarmgen": lambda x: apply(name, x, level, rng), "reference": lambda x: ref(x, level)}  # noqa: B023 (timed in this iteration)
            ms = {k: [] for k in fns}
            for k in range(args.rounds):
                for who in alternating(list(fns), k):
                    ms[who].append(per_image_ms(fns[who], imgs))
            ours, theirs = statistics.median(ms["swarmgen"]), statistics.median(ms["reference"])
            rows.append([name, level, rep.figure(f"{name}.{level}.swarmgen_ms", ours, ".2f"),
                         rep.figure(f"{name}.{level}.reference_ms", theirs, ".2f"),
                         rep.figure(f"{name}.{level}.ratio", theirs / ours, ".1f") + "x"])
    rep.table(["type", "level", "swarmgen ms", "imagecorruptions ms", "ratio"], rows)
    rep.figure("images", len(imgs))
    rep.save(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
