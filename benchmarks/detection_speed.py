"""Detection plus sub-pixel refinement on 2-megapixel images, one core.

    python benchmarks/detection_speed.py [--repeat 10]

Renders a 1920 x 1080 view of each target (a 9 x 6 chessboard, a 12 x 9 ChArUco board, 24 ring stickers,
24 cross stickers, over a textured wall), then times selfcal's detector on it (OpenCV limited to one
thread): the median over the repeats of detect + refine for every feature in the image.
"""

from __future__ import annotations

import argparse
import platform
import time

import cv2
import numpy as np

from selfcal.vision.boards import BoardDetector, BoardSpec
from selfcal.vision.points import CircleDetector, CrossDetector
from selfcal.geometry import make_transform
from selfcal.sim.render import Card, Renderer, background_card, board_card, sticker_cards
from selfcal.sim.world import World

K = np.array([[1400.0, 0, 959.5], [0, 1400.0, 539.5], [0, 0, 1]])
SIZE = (1920, 1080)


def scene(points):
    T_flange_camera = np.eye(4)
    return World(K=K, T_flange_camera=T_flange_camera, points_base=points, T_base_flange=np.eye(4)[None],
                 names=("s0",), kinds=("reference",), image_size=SIZE)


def charuco_card(T, cols, rows, square):
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_1000)
    board = cv2.aruco.CharucoBoard((cols, rows), square, 0.75 * square, dictionary)
    px = 40
    image = board.generateImage((cols * px, rows * px), marginSize=0, borderBits=1)
    texture = np.pad(image.astype(np.float32) / 255 * 0.8 + 0.1, px // 2, constant_values=0.9)
    margin = square / 2
    return Card(T @ make_transform(np.eye(3), [-margin, -margin, 0]), (cols * square + 2 * margin,
                                                                      rows * square + 2 * margin), texture)


def grid_points(n_x, n_y, depth):
    xs, ys = np.meshgrid(np.linspace(-450, 450, n_x), np.linspace(-250, 250, n_y))
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, depth)]) + np.random.default_rng(0).normal(
        0, [10, 10, 60], (xs.size, 3))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    renderer = Renderer(K, SIZE, supersample=2)
    camera = np.eye(4)
    cases = {}
    T_board = make_transform(np.eye(3), [-250.0, -160.0, 900.0])
    board, _ = board_card(T_board, 9, 6, 50.0)
    cases["chessboard:9x6"] = ([board], BoardDetector(BoardSpec("chessboard", 9, 6, 50.0)))
    cases["charuco:12x9:40:DICT_5X5_1000"] = ([charuco_card(make_transform(np.eye(3), [-240.0, -180.0, 800.0]), 12, 9,
                                                            40.0)],
                                              BoardDetector(BoardSpec("charuco", 12, 9, 40.0, "DICT_5X5_1000")))
    world = scene(grid_points(6, 4, 1000.0))
    cases["circles (24 rings)"] = (sticker_cards(world, "rings", size_mm=40), CircleDetector())
    cases["crosses (24)"] = (sticker_cards(world, "crosses", size_mm=40), CrossDetector())
    wall = background_card(world, rng)
    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_implementation()} "
          f"{platform.python_version()}, OpenCV {cv2.__version__}, one thread")
    print("| target | features found | median ms per image | min ms |")
    print("|---|---|---|---|")
    for name, (cards, detector) in cases.items():
        image = renderer.render(cards + [wall], camera, blur_px=0.8, noise=2.0, rng=rng)
        times, found = [], 0
        for _ in range(args.repeat):
            start = time.perf_counter()
            if isinstance(detector, BoardDetector):
                corners = detector.detect(image)
                found = int(np.all(np.isfinite(corners), axis=1).sum())
            else:
                candidates = detector.candidates(image)
                refined = detector.refine(image, candidates.xy, candidates.size)
                found = int(np.all(np.isfinite(refined), axis=1).sum())
            times.append(1000 * (time.perf_counter() - start))
        print(f"| {name} | {found} | {np.median(times):.1f} | {np.min(times):.1f} |")


if __name__ == "__main__":
    main()
