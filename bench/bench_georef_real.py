"""Geo-location of real photos with their metadata: the same ground feature seen in two overlapping
dji_brighton photos (DJI Phantom 3, nadir, about 40 m up), located from each photo's EXIF GPS and DJI
gimbal attitude alone, on the plane of the take-off point and on the ODM point cloud ``model.laz``.

    .venv/bin/python bench/bench_georef_real.py

Features: SIFT correspondences between consecutive photos (8000 at a quarter of the size, ratio test,
verified by the epipolar geometry alone). For each, the distance between its two locations, and whether
it lies within their stated uncertainty (the squared Mahalanobis distance under the sum of the two
covariances within 9.21, chi-square 99 % with 2 degrees of freedom). Both the photos' errors and the
ground model's show in the distance; the plane misplaces what stands above the ground (trees, the
pier's railings) by the parallax between the two views, the terrain does not.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

from aiip_services import locating
from aiip_services.core.georef import locate_on_ground
from bbcs.dem import read_elevation
from bbcs.ground import HIT, Plane

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "dji_brighton"
SIGMA_M, SIGMA_DEG = 3.0, 2.0


def correspondences(a: Path, b: Path, scale: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixels (N, 2) of two photos, full resolution."""
    grey = [cv2.resize(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            for p in (a, b)]
    sift = cv2.SIFT_create(8000)
    (ka, da), (kb, db) = (sift.detectAndCompute(g, None) for g in grey)
    pairs = [m for m, n in cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2) if m.distance < 0.75 * n.distance]
    pa = np.float64([ka[m.queryIdx].pt for m in pairs])
    pb = np.float64([kb[m.trainIdx].pt for m in pairs])
    _, mask = cv2.findFundamentalMat(pa, pb, cv2.USAC_MAGSAC, 1.0, 0.9999, 10000)
    keep = mask.ravel() == 1
    return (pa[keep] + 0.5) / scale - 0.5, (pb[keep] + 0.5) / scale - 0.5


def consistency(first: Path, second: Path) -> dict[str, dict]:
    """For each ground (the plane, the point cloud): distances (N,) between the two locations of each
    feature and their squared Mahalanobis distances (N,)."""
    view_a = locating.from_photo(first, None, SIGMA_M, SIGMA_DEG)
    view_b = locating.from_photo(second, None, SIGMA_M, SIGMA_DEG, frame=view_a.frame)
    pa, pb = correspondences(first, second)
    grounds = {"plane of the take-off point": Plane()}
    if (DATA / "model.laz").exists():
        grounds["model.laz point cloud"] = read_elevation(DATA / "model.laz", view_a.frame)
    out = {}
    for name, ground in grounds.items():
        points_a, cov_a, why_a = locate_on_ground(view_a.pose, view_a.cov, view_a.camera, pa, ground, 1.0)
        points_b, cov_b, why_b = locate_on_ground(view_b.pose, view_b.cov, view_b.camera, pb, ground, 1.0)
        both = (why_a == HIT) & (why_b == HIT)
        d = points_a[both, :2] - points_b[both, :2]
        S = cov_a[both] + cov_b[both]
        out[name] = {"distance_m": np.linalg.norm(d, axis=1),
                     "mahalanobis2": np.einsum("ni,nij,nj->n", d, np.linalg.inv(S), d),
                     "located": int(both.sum()), "features": len(pa)}
    return out


def main() -> None:
    photos = sorted(DATA.glob("images/*.JPG"))
    if len(photos) < 2:
        sys.exit(f"skipped: no dji_brighton photos under {DATA}")
    print("the same feature located from two overlapping photos (EXIF GPS, DJI attitude; 1-sigma 3 m, 2 deg, 1 px)")
    for first, second in zip(photos, photos[1:]):
        start = time.perf_counter()
        results = consistency(first, second)
        for name, r in results.items():
            d, m2 = r["distance_m"], r["mahalanobis2"]
            print(f"{first.name} & {second.name} on the {name}: {r['located']} of {r['features']} features located "
                  f"in both; distance median {np.median(d):.2f} m, 90 % {np.percentile(d, 90):.2f} m; within the "
                  f"stated ellipses (99 %) {100 * np.mean(m2 <= 9.21):.1f} %", flush=True)
        print(f"  ({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
