"""Detection accuracy on rendered images against the true projections (the tables of docs/detection.md).

    python scripts/detection_accuracy.py        # about four minutes

For each detector, at several blur and noise levels, the rich scene's 8 points are rendered at its 11
stations (88 observations, stickers of 30 mm at 400-600 mm, a textured wall behind) and detected at the
true point's nearest candidate; the chessboard is a 9 x 6 board of 30 mm squares seen from the same 11
stations; natural features are 200 tracks on the textured wall alone. Bias is the mean error vector's
length, spread the RMS of the errors about their mean.
A second table measures the perspective bias of filled circles (the centre of the imaged ellipse is not
the image of the circle's centre) against sticker size, and what rings correct of it.
"""

from __future__ import annotations

import numpy as np

from selfcal.vision.boards import BoardDetector, BoardSpec
from selfcal.vision.points import CircleDetector, CrossDetector
from selfcal.vision.template import extract_patch, match_template
from selfcal.geometry import make_transform
from selfcal.sim.render import Renderer, background_card, board_card, project_world_points, sticker_cards
from selfcal.sim.scenes import rich_world

LEVELS = [(0.5, 0.0), (1.0, 2.0), (2.0, 5.0)]


def errors_points(world, renderer, feature, detector, blur, noise, rng, wall):
    cards = sticker_cards(world, feature) + [wall]
    truth = world.project()
    errors = []
    for station, T in enumerate(world.T_base_flange):
        image = renderer.render(cards, T @ world.T_flange_camera, blur_px=blur, noise=noise, rng=rng)
        candidates = detector.candidates(image)
        index = [int(np.argmin(np.linalg.norm(candidates.xy - p, axis=1))) for p in truth[station]]
        errors.append(detector.refine(image, candidates.xy[index], candidates.size[index]) - truth[station])
    return np.concatenate(errors)


def errors_template(world, renderer, blur, noise, rng, wall):
    cards = sticker_cards(world, "crosses") + [wall]
    truth = world.project()
    reference = renderer.render(cards, world.T_base_flange[0] @ world.T_flange_camera, blur_px=blur, noise=noise,
                                rng=rng)
    patches = [extract_patch(reference, p, 20) for p in truth[0]]
    errors = []
    for station in range(1, len(world.names)):
        image = renderer.render(cards, world.T_base_flange[station] @ world.T_flange_camera, blur_px=blur,
                                noise=noise, rng=rng)
        for k, p in enumerate(truth[station]):
            # the prediction a rough calibration would give: the truth, off by a few pixels
            position, _, _ = match_template(image, patches[k], p + rng.normal(0, 2, 2), _affine(world, k, station),
                                            8)
            errors.append(position - p if position is not None else [np.nan, np.nan])
    return np.array(errors)


def _affine(world, k, station):
    """The true local linear map of a patch around point k, reference to station."""
    T_base_camera_ref = world.T_base_flange[0] @ world.T_flange_camera
    point = world.points_base[k]
    step = (np.linalg.inv(T_base_camera_ref) @ np.append(point, 1))[2] / world.K[0, 0]
    offsets = np.array([point, point + step * T_base_camera_ref[:3, 0], point + step * T_base_camera_ref[:3, 1]])
    ref = project_world_points(world, offsets)[0]
    there = project_world_points(world, offsets)[station]
    return np.column_stack([there[1] - there[0], there[2] - there[0]]) @ np.linalg.inv(
        np.column_stack([ref[1] - ref[0], ref[2] - ref[0]]))


def errors_board(world, renderer, blur, noise, rng, wall):
    T_base_camera = world.T_base_flange[0] @ world.T_flange_camera
    card, corners = board_card(T_base_camera @ make_transform(np.eye(3), [-150.0, -105.0, 500.0]), 9, 6, 30.0)
    truth = project_world_points(world, corners)
    detector = BoardDetector(BoardSpec("chessboard", 9, 6, 30.0))
    errors = []
    for station, T in enumerate(world.T_base_flange):
        image = renderer.render([card, wall], T @ world.T_flange_camera, blur_px=blur, noise=noise, rng=rng)
        found = detector.detect(image)
        if not np.isfinite(found).any():
            continue
        if np.nanmedian(np.linalg.norm(found - truth[station], axis=1)) > np.nanmedian(
                np.linalg.norm(found[::-1] - truth[station], axis=1)):
            found = found[::-1]
        errors.append(found - truth[station])
    return np.concatenate(errors)


def errors_features(world, renderer, blur, noise, rng, wall, subpixel=True):
    """Natural features on the wall alone: each observation against the true projection of its track's point
    (triangulated with the true camera, so a track's own offset on the wall is absorbed)."""
    import tempfile
    from pathlib import Path

    import cv2

    from selfcal.camera import Distortion, project
    from selfcal.geometry import invert_transform
    from selfcal.solvers.engine.triangulation import triangulate_points
    from selfcal.vision import feature_tracking
    from selfcal.vision.extract import extract

    with tempfile.TemporaryDirectory() as folder:
        paths = []
        for name, T in zip(world.names, world.T_base_flange):
            paths.append(Path(folder) / f"{name}.png")
            cv2.imwrite(str(paths[-1]), renderer.render([wall], T @ world.T_flange_camera, blur_px=blur, noise=noise,
                                                        rng=rng))
        original = feature_tracking.FeatureTracker.subpixel
        if not subpixel:  # the keypoints' own positions, to show what the sub-pixel step adds
            feature_tracking.FeatureTracker.subpixel = lambda self, calibration, points, columns: None
        try:
            session = extract(paths, world.T_base_flange, length_unit="mm", detector="features").session
        finally:
            feature_tracking.FeatureTracker.subpixel = original
    T_base_camera = world.T_base_flange @ world.T_flange_camera  # the session keeps the world's order (ref first)
    points = triangulate_points(world.K, np.zeros(4), T_base_camera, session.points_px)
    predicted = project(world.K, Distortion(), invert_transform(T_base_camera), points)
    return (session.points_px - predicted).reshape(-1, 2)


def summary(errors):
    errors = errors[np.all(np.isfinite(errors), axis=1)]
    bias = errors.mean(axis=0)
    spread = np.sqrt(((errors - bias) ** 2).sum(axis=1).mean())
    return np.linalg.norm(bias), spread, np.abs(errors).max(), len(errors)


def main():
    world = rich_world()
    renderer = Renderer(world.K, world.image_size, supersample=3)
    rng = np.random.default_rng(0)
    wall = background_card(world, rng)
    print("| detector | blur (px) | noise (gray levels) | bias (px) | spread (px) | largest error (px) | n |")
    print("|---|---|---|---|---|---|---|")
    for name in ("rings (circles)", "filled dots (circles)", "crosses", "chessboard:9x6", "template (crosses)",
                 "features (wall), keypoints only", "features (wall)"):
        for blur, noise in LEVELS:
            if name.startswith("rings"):
                errors = errors_points(world, renderer, "rings", CircleDetector(), blur, noise, rng, wall)
            elif name.startswith("filled"):
                errors = errors_points(world, renderer, "circles", CircleDetector(), blur, noise, rng, wall)
            elif name == "crosses":
                errors = errors_points(world, renderer, "crosses", CrossDetector(), blur, noise, rng, wall)
            elif name.startswith("chessboard"):
                errors = errors_board(world, renderer, blur, noise, rng, wall)
            elif name.startswith("template"):
                errors = errors_template(world, renderer, blur, noise, rng, wall)
            else:
                errors = errors_features(world, renderer, blur, noise, rng, wall, subpixel="only" not in name)
            bias, spread, largest, n = summary(errors)
            print(f"| {name} | {blur} | {noise} | {bias:.3f} | {spread:.3f} | {largest:.2f} | {n} |")
    print()
    print("Perspective bias of circle centres against sticker size (blur 0.7 px, no noise; radius = 0.35 x size):")
    print()
    print("| sticker (mm) | imaged radius (px) | filled dots: median error (px) | rings: median error (px) |")
    print("|---|---|---|---|")
    for size in (10, 20, 30, 40):
        medians, radius = [], None
        for feature in ("circles", "rings"):
            cards = sticker_cards(world, feature, size_mm=size)  # no wall: neighbouring stickers only
            truth = world.project()
            values = []
            for station in (0, 3, 7, 9):
                image = renderer.render(cards, world.T_base_flange[station] @ world.T_flange_camera, blur_px=0.7,
                                        background=0.5)
                candidates = CircleDetector(min_radius=2.0).candidates(image)
                index = [int(np.argmin(np.linalg.norm(candidates.xy - p, axis=1))) for p in truth[station]]
                radius = np.median(candidates.size[index])
                refined = CircleDetector(min_radius=2.0).refine(image, candidates.xy[index], candidates.size[index])
                values.append(np.linalg.norm(refined - truth[station], axis=1))
            medians.append(np.nanmedian(np.concatenate(values)))
        print(f"| {size} | {radius:.1f} | {medians[0]:.3f} | {medians[1]:.3f} |")


if __name__ == "__main__":
    main()
