"""Natural-feature extraction on the real kuka3 room without its board (29 images, 1928 x 1208), one core.

    python benchmarks/feature_extraction.py [--counts 50,200,500] [--detectors]

For each ``--points auto:N``: wall time and peak memory of ``extract(..., detector="features")`` in a fresh
process (OpenCV and BLAS limited to one thread), the points and observations kept. With ``--detectors``:
how many matches with the reference image 11 each keypoint setting gives per station after the
fundamental-matrix check, and how many of those lie within 1.5 px of the epipolar line that OpenCV's board
calibration of the original images predicts (the right matches).
Needs ../shared/data (rwhe-kuka3-noboard, and rwhe-kuka3 for --detectors).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

RUN = """
import json, time, sys
import cv2, numpy as np
from pathlib import Path
cv2.setNumThreads(1)
from selfcal.io.pose_files import read_rowmajor4x4
from selfcal.vision.extract import extract
from selfcal.lab.memory import peak_memory_gb
folder = Path(sys.argv[1])
poses = read_rowmajor4x4(folder / "RobotPosesVec.txt")
images = sorted(folder.glob("*.png"))
start = time.perf_counter()
session = extract(images, poses, length_unit="m", detector="features", points=sys.argv[2]).session
seconds = time.perf_counter() - start
seen = np.all(np.isfinite(session.points_px), axis=2)
print(json.dumps({"seconds": seconds, "peak_gb": peak_memory_gb(),
                  "points": session.n_points, "observations": int(seen.sum())}))
"""


def time_extractions(counts: list[int]) -> None:
    folder = DATA / "rwhe-kuka3-noboard"
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, one core")
    print("| --points | time (s) | peak memory (GB) | points | observations |")
    print("|---|---|---|---|---|")
    for count in counts:
        done = subprocess.run([sys.executable, "-c", RUN, str(folder), f"auto:{count}"], capture_output=True,
                              text=True, env={**os.environ, **ONE_THREAD}, check=True)
        row = json.loads(done.stdout.strip().splitlines()[-1])
        print(f"| auto:{count} | {row['seconds']:.1f} | {row['peak_gb']:.2f} | {row['points']} | "
              f"{row['observations']} |")


def compare_detectors() -> None:
    import cv2
    import numpy as np

    from selfcal.camera import undistort_pixels
    from selfcal.geometry import invert_transform, skew_matrix
    from selfcal.io.pose_files import read_rowmajor4x4
    from selfcal.lab.opencv_board import calibrate_with_board
    from selfcal.vision.boards import BoardSpec, detect_in_files
    from selfcal.vision.keypoints import EPIPOLAR_PX, Keypoints, detect_keypoints, match_keypoints

    cv2.setNumThreads(1)
    board_folder, folder = DATA / "rwhe-kuka3", DATA / "rwhe-kuka3-noboard"
    poses = read_rowmajor4x4(board_folder / "RobotPosesVec.txt")
    poses[:, :3, 3] *= 1000.0
    board = BoardSpec("charuco", 12, 9, 60.0, "DICT_5X5_1000", 45.0)
    corners = detect_in_files([board_folder / f"{i:02d}.png" for i in range(1, 30)], board)
    reference = calibrate_with_board(corners, board.object_points(), poses, (1928, 1208))
    K, dist, T = reference.K, reference.distortion[:4], reference.T_flange_camera["park"]
    gray = [cv2.imread(str(folder / f"{i:02d}.png"), cv2.IMREAD_GRAYSCALE) for i in range(1, 30)]

    def default_sift(image):
        found, descriptors = cv2.SIFT_create(nfeatures=6000).detectAndCompute(image, None)
        return Keypoints(np.array([k.pt for k in found]), descriptors, np.array([k.size for k in found]))

    ref = 10  # image 11
    for name, detect in (("SIFT, OpenCV defaults", default_sift), ("selfcal: CLAHE + SIFT contrast 0.01", detect_keypoints)):
        found = [detect(image) for image in gray]
        verified, right = [], []
        for s in range(29):
            if s == ref:
                continue
            ia, ib = match_keypoints(found[ref], found[s])
            T_s_ref = invert_transform(poses[s] @ T) @ poses[ref] @ T
            F = np.linalg.inv(K).T @ skew_matrix(T_s_ref[:3, 3]) @ T_s_ref[:3, :3] @ np.linalg.inv(K)
            a = np.column_stack([undistort_pixels(K, dist, found[ref].xy[ia]), np.ones(len(ia))])
            b = np.column_stack([undistort_pixels(K, dist, found[s].xy[ib]), np.ones(len(ib))])
            lines = a @ F.T
            distance = np.abs(np.sum(lines * b, axis=1)) / np.hypot(lines[:, 0], lines[:, 1])
            verified.append(len(ia))
            right.append(int((distance < EPIPOLAR_PX).sum()))
        print(f"{name}: verified matches with image 11 per station {min(verified)}-{max(verified)} "
              f"(median {int(np.median(verified))}); right {min(right)}-{max(right)} (median {int(np.median(right))})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default="50,200,500")
    parser.add_argument("--detectors", action="store_true")
    args = parser.parse_args()
    time_extractions([int(c) for c in args.counts.split(",")])
    if args.detectors:
        compare_detectors()


if __name__ == "__main__":
    main()
