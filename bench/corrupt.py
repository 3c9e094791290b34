"""Corruption speed against imagecorruptions 1.1.2, one thread, 224 x 224, same images.

    .venv/bin/python bench/corrupt.py [--images 20] [--data DIR]

For every registered corruption that has an imagecorruptions counterpart and every
intensity 1..5, prints ms per image for swarmgen and for the reference (measured in
the same run, interleaved, on the same images: views of DIR if given, else
procedural test images) and the ratio reference / swarmgen.
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2
import numpy as np

from swarmgen.corrupt import apply, names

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


def timed(fn, imgs, rounds=3) -> float:
    per = []
    for _ in range(rounds):
        t = time.perf_counter()
        for x in imgs:
            fn(x)
        per.append((time.perf_counter() - t) / len(imgs) * 1000)
    return statistics.median(per)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=20)
    ap.add_argument("--data", default=None, help="a swarmgen dataset to take views from")
    ap.add_argument("--types", default=None, help="comma-separated subset")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    np.float_ = np.float64  # imagecorruptions' fog predates NumPy 2
    imgs = images(args.images, args.data)
    todo = args.types.split(",") if args.types else [n for n in names() if n in REFERENCE or n == "mb+sn"]
    print(f"{len(imgs)} images 224x224, one thread; ms per image (median of 3 rounds)")
    print(f"{'type':15s} {'level':>5s} {'swarmgen':>9s} {'reference':>10s} {'ratio':>6s}")
    for name in todo:
        ref = reference_fn(name)
        for level in range(1, 6):
            rng = np.random.default_rng(level)
            np.random.seed(level)
            ours = timed(lambda x: apply(name, x, level, rng), imgs)
            theirs = timed(lambda x: ref(x, level), imgs)
            print(f"{name:15s} {level:5d} {ours:9.2f} {theirs:10.2f} {theirs / ours:6.1f}x", flush=True)


if __name__ == "__main__":
    main()
