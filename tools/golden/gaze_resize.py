"""Golden fixtures for focusdrive-metrics' map resizing: Pillow's bilinear resize.

Run: pip install numpy pillow && python tools/golden/gaze_resize.py
Writes crates/metrics/tests/fixtures/resize/: for each case an input PNG and the
map Pillow makes of it with Image.resize((256, 256), Image.BILINEAR), which is what
torchvision.transforms.Resize((256, 256)) does to the W3DA ground truth (a PIL
image). 16-bit inputs are converted to Pillow mode "I" before resizing and saved
back as 16-bit PNGs.
"""
import json
import pathlib

import numpy as np
from PIL import Image

OUT = pathlib.Path(__file__).resolve().parents[2] / "crates/metrics/tests/fixtures/resize"


def smooth_map(rng, w, h, peak):
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    m = np.zeros((h, w))
    for _ in range(3):
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        sx, sy = rng.uniform(0.03, 0.2) * w, rng.uniform(0.03, 0.2) * h
        m += rng.uniform(0.3, 1.0) * np.exp(-((xx - cx) ** 2 / (2 * sx**2) + (yy - cy) ** 2 / (2 * sy**2)))
    m += rng.uniform(0, 0.05, size=m.shape)  # texture, so rounding paths are exercised
    return np.rint(np.clip(m / m.max(), 0, 1) * peak)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20261214)
    cases = []
    for name, (w, h), bits, target in [
        ("down_320x180", (320, 180), 8, (256, 256)),
        ("down_640x360", (640, 360), 8, (256, 256)),
        ("up_100x60", (100, 60), 8, (256, 256)),
        ("odd_257x255", (257, 255), 8, (256, 256)),
        ("wide_300x40_to_64x48", (300, 40), 8, (64, 48)),
        ("sixteen_320x180", (320, 180), 16, (256, 256)),
    ]:
        levels = smooth_map(rng, w, h, 255 if bits == 8 else 65535)
        if bits == 8:
            img = Image.fromarray(levels.astype(np.uint8), mode="L")
            out = img.resize(target, Image.BILINEAR)
        else:
            img = Image.fromarray(levels.astype(np.uint16))
            out = img.convert("I").resize(target, Image.BILINEAR)
            out = Image.fromarray(np.asarray(out).astype(np.uint16))
        img.save(OUT / f"{name}.in.png")
        out.save(OUT / f"{name}.out.png")
        cases.append({"name": name, "input": [w, h], "output": list(target), "bits": bits})
    (OUT / "cases.json").write_text(json.dumps({"generator": "tools/golden/gaze_resize.py", "cases": cases}, indent=1))


if __name__ == "__main__":
    main()
