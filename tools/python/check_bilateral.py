#!/usr/bin/env python3
"""Compare netinspect-detector's bilateral filter with OpenCV's.

Fixtures are written by the detector's unit test `write_bilateral_fixtures`:

    NETINSPECT_BILATERAL_DIR=/tmp/bf cargo test -p netinspect-detector write_bilateral_fixtures
    python3 tools/python/check_bilateral.py /tmp/bf

For every `<name>_input.png` it runs cv2.bilateralFilter(src, d, sc, ss)
(IPP on, as the pip wheel does by default, and IPP off = the generic code the
Rust port follows) and prints the mean absolute difference against
`<name>_ours_fma.png` / `<name>_ours_sep.png`, the binary images against
`<name>_ours_binary.png`, and the single-threaded OpenCV time per call.
Needs: pip install opencv-python-headless numpy.
"""
import argparse
import glob
import json
import os
import time

import cv2
import numpy as np


def load(p):
    img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SystemExit(f"cannot read {p}")
    return img


def bench(fn, n):
    fn()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    ts.sort()
    return {"median_ms": ts[len(ts) // 2] * 1e3, "min_ms": ts[0] * 1e3}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--d", type=int, default=9)
    ap.add_argument("--sigma-color", type=float, default=75.0)
    ap.add_argument("--sigma-space", type=float, default=75.0)
    ap.add_argument("--threshold", type=int, default=90)
    ap.add_argument("--runs", type=int, default=50)
    a = ap.parse_args()
    cv2.setNumThreads(1)
    out = {"opencv": cv2.__version__, "params": vars(a), "images": []}
    for inp in sorted(glob.glob(os.path.join(a.dir, "*_input.png"))):
        name = os.path.basename(inp)[: -len("_input.png")]
        src = load(inp)
        rec = {"name": name}
        for ipp in (True, False):
            cv2.ipp.setUseIPP(ipp)
            ref = cv2.bilateralFilter(src, a.d, a.sigma_color, a.sigma_space)
            tag = "ipp" if ipp else "noipp"
            rec[f"ms_{tag}_1thread"] = bench(
                lambda: cv2.bilateralFilter(src, a.d, a.sigma_color, a.sigma_space), a.runs)
            for acc in ("fma", "sep"):
                p = os.path.join(a.dir, f"{name}_ours_{acc}.png")
                if not os.path.exists(p):
                    continue
                ours = load(p).astype(np.int32)
                diff = np.abs(ours - ref.astype(np.int32))
                rec[f"{tag}_vs_{acc}"] = {
                    "mad": float(diff.mean()),
                    "max": int(diff.max()),
                    "n_diff": int((diff > 0).sum()),
                }
            pb = os.path.join(a.dir, f"{name}_ours_binary.png")
            if os.path.exists(pb):
                _, refb = cv2.threshold(ref, a.threshold - 1, 255, cv2.THRESH_BINARY)
                rec[f"{tag}_binary_n_diff"] = int((load(pb) != refb).sum())
        cv2.ipp.setUseIPP(True)
        out["images"].append(rec)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
