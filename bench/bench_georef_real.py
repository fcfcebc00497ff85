"""Geo-location of real photos with their metadata: the same ground feature seen in two overlapping
dji_brighton photos (DJI Phantom 3, nadir, about 40 m up), located from each photo's EXIF GPS and DJI
gimbal attitude alone, on the plane of the take-off point and on the ODM point cloud ``model.laz``
(evaluation.overlap).

    .venv/bin/python bench/bench_georef_real.py

For each feature, the distance between its two locations, and whether it lies within their stated
uncertainty (chi-square 99 %, 2 degrees of freedom). The photos' errors and the ground model's both show
in the distance: the plane misplaces whatever is not at the take-off point's height by the parallax
between the two views; the terrain does not. A bias both photos share (the GPS's) cancels.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from aiip_services import locating
from evaluation.overlap import agreement, correspondences
from geometry.dem import read_elevation
from geometry.ground import Plane

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "dji_brighton"
SIGMA_M, SIGMA_DEG = 3.0, 2.0


def main() -> None:
    photos = sorted(DATA.glob("images/*.JPG"))
    if len(photos) < 2:
        sys.exit(f"skipped: no dji_brighton photos under {DATA}")
    print("the same feature located from two overlapping photos (EXIF GPS, DJI attitude; 1-sigma 3 m, 2 deg, 1 px)")
    for first, second in zip(photos, photos[1:]):
        start = time.perf_counter()
        view_a = locating.from_photo(first, None, SIGMA_M, SIGMA_DEG)
        view_b = locating.from_photo(second, None, SIGMA_M, SIGMA_DEG, frame=view_a.frame)
        pa, pb = correspondences(first, second)
        grounds = {"plane of the take-off point": Plane()}
        if (DATA / "model.laz").exists():
            grounds["model.laz point cloud"] = read_elevation(DATA / "model.laz", view_a.frame)
        for name, ground in grounds.items():
            r = agreement(view_a, view_b, pa, pb, ground)
            if not r.located:
                print(f"{first.name} & {second.name} on the {name}: none of {r.features} features located in both")
                continue
            d = r.distance_m
            print(f"{first.name} & {second.name} on the {name}: {r.located} of {r.features} features located in "
                  f"both; distance median {np.median(d):.2f} m, 90 % {np.percentile(d, 90):.2f} m; within the "
                  f"stated ellipses (99 %) {100 * r.within_ellipses:.1f} %", flush=True)
        print(f"  ({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
