"""The natural-scene pipeline stage by stage on the real kuka3 room without its board (29 images,
1928 x 1208), with its keypoint floor measured in the same run.

    python benchmarks/natural_stages.py [--jobs 1,2]

For each ``--jobs``: wall time of reading the images, finding the keypoints, matching the station pairs,
assembling the tracks, the RANSAC start, the growth rounds (guided matching, cleaning and their rough
calibrations), the sub-pixel alignment, the selection, the robust solves that drop wrong observations, and
``selfcal solve`` of the session with its defaults (the outlier screening included), each in a fresh
process. The floor is SIFT with CLAHE at 1400 px (:func:`selfcal.vision.keypoints.detect_keypoints`) over
the same images on one thread, OpenCV limited to one thread; the ratios are to it.
Needs ../shared/data (rwhe-kuka3-noboard).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"

RUN = r"""
import json, sys, threading, time
from pathlib import Path
jobs = int(sys.argv[2])
import selfcal.vision.extract as extract_module
import selfcal.vision.feature_tracking as tracking
from selfcal.io.pose_files import read_rowmajor4x4
from selfcal.solvers import calibrate

seconds, depth, marks = {}, threading.local(), {}

def timed(module, name, stage):
    inner = getattr(module, name)
    def wrapper(*args, **kwargs):
        if getattr(depth, "n", 0):  # inside another stage: its time is that stage's
            return inner(*args, **kwargs)
        depth.n, start = 1, time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            depth.n = 0
            seconds[stage] = seconds.get(stage, 0.0) + time.perf_counter() - start
    setattr(module, name, wrapper)

def last_end(module, name, mark):  # threads: the stage ends when its last call does
    inner = getattr(module, name)
    def wrapper(*args, **kwargs):
        out = inner(*args, **kwargs)
        marks[mark] = max(marks.get(mark, 0.0), time.perf_counter())
        return out
    setattr(module, name, wrapper)

timed(extract_module, "load_gray", "read images")
last_end(tracking, "detect_keypoints", "keypoints")
timed(tracking, "match_pairs", "pairs")
timed(tracking, "assemble_tracks", "tracks")
Tracker = tracking.FeatureTracker
for name, stage in (("start", "start (RANSAC)"), ("grow", "growth"), ("clean", "growth"), ("_calibrate", "growth"),
                    ("subpixel", "sub-pixel"), ("choose", "selection"), ("drop_wrong", "wrong tracks")):
    timed(Tracker, name, stage)
init = Tracker.__init__
def tracker_init(self, *args, **kwargs):
    marks["init"] = time.perf_counter()
    init(self, *args, **kwargs)
Tracker.__init__ = tracker_init

folder = Path(sys.argv[1])
poses = read_rowmajor4x4(folder / "RobotPosesVec.txt")
images = sorted(folder.glob("*.png"))
start = time.perf_counter()
session = extract_module.extract(images, poses, length_unit="m", detector="features", jobs=jobs).session
seconds["extract (all)"] = time.perf_counter() - start
seconds["keypoints"] = marks["keypoints"] - marks["init"]
start = time.perf_counter()
calibration = calibrate(session)
seconds["solve (defaults)"] = time.perf_counter() - start
print(json.dumps(seconds))
"""

FLOOR = r"""
import json, sys, time
from pathlib import Path
import cv2
cv2.setNumThreads(1)
from selfcal.vision.extract import load_gray
from selfcal.vision.keypoints import detect_keypoints
gray = [load_gray(p) for p in sorted(Path(sys.argv[1]).glob("*.png"))]
start = time.perf_counter()
for image in gray:
    detect_keypoints(image)
print(json.dumps({"floor": time.perf_counter() - start}))
"""

STAGES = ("read images", "keypoints", "pairs", "tracks", "start (RANSAC)", "growth", "sub-pixel", "selection",
          "wrong tracks", "extract (all)", "solve (defaults)")


def run(script: str, *args: str) -> dict[str, float]:
    done = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", default="1,2")
    jobs = [int(j) for j in parser.parse_args().jobs.split(",")]
    folder = str(DATA / "rwhe-kuka3-noboard")
    floor = run(FLOOR, folder)["floor"]
    columns = {j: run(RUN, folder, str(j)) for j in jobs}
    print("| stage | " + " | ".join(f"--jobs {j} (s)" for j in jobs) + " |")
    print("|---|" + "---|" * len(jobs))
    for stage in STAGES:
        print(f"| {stage} | " + " | ".join(f"{columns[j].get(stage, 0.0):.1f}" for j in jobs) + " |")
    total = {j: columns[j]["extract (all)"] + columns[j]["solve (defaults)"] for j in jobs}
    print("| extract + solve | " + " | ".join(f"{total[j]:.1f}" for j in jobs) + " |")
    print(f"| keypoint floor (one thread) | {floor:.1f} |" + " |" * (len(jobs) - 1))
    print("| extract + solve / floor | " + " | ".join(f"{total[j] / floor:.2f} x" for j in jobs) + " |")


if __name__ == "__main__":
    main()
