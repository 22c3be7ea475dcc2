"""Natural feature points before any calibration: keypoints in every image, matched between stations,
verified by two-view geometry and assembled into multi-view tracks.

* Keypoints: SIFT after contrast equalisation (CLAHE) with a low contrast threshold. Measured on the real
  kuka3 room without its board (``docs/detection.md``): OpenCV's default SIFT finds 0-41 verified matches per
  station pair in that dark scene, this setting 40-380.
* Pairs: every station with the reference, and each station with the :data:`PAIRS_PER_IMAGE` stations
  whose flange orientation is nearest (the flange's relative rotation is the camera's, whatever the
  mount): views that overlap, without the cost of matching all pairs.
* Matches: nearest descriptors with Lowe's ratio test, kept when they fit one fundamental matrix (MAGSAC)
  within :data:`EPIPOLAR_PX` -- valid for any scene and any motion.
* Tracks: the connected components of the match graph; a component with two keypoints in one image
  contradicts itself and is dropped.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from selfcal.geometry import rotation_difference_deg

#: Keypoints kept per image (the strongest).
FEATURES_PER_IMAGE = 6000
#: Largest image side SIFT sees (larger images are reduced for speed: about 2x faster on 2-megapixel images).
DETECTION_SIZE = 1400
#: SIFT's contrast threshold (OpenCV's default is 0.04; dark rooms need less).
CONTRAST_THRESHOLD = 0.01
#: CLAHE clip limit and tile grid.
CLAHE_CLIP, CLAHE_TILES = 3.0, 8
#: Each image is matched with the reference and with this many stations of nearest orientation.
PAIRS_PER_IMAGE = 6
#: Lowe's ratio and the fundamental matrix's inlier distance in pixels.
RATIO, EPIPOLAR_PX = 0.8, 1.5
#: Fewest verified matches for a station pair to count.
MIN_PAIR_MATCHES = 15


@dataclass(frozen=True)
class Keypoints:
    """The keypoints of one image: positions ``xy (K, 2)`` in pixels, ``descriptors (K, 128)`` float32 and
    ``size (K,)`` (SIFT's diameter in pixels)."""

    xy: np.ndarray
    descriptors: np.ndarray
    size: np.ndarray


def detect_keypoints(image: np.ndarray, mask: np.ndarray | None = None,
                     count: int = FEATURES_PER_IMAGE) -> Keypoints:
    """SIFT keypoints of an 8-bit gray image after CLAHE; ``mask (H, W)`` uint8, 0 where none may be.

    Images larger than :data:`DETECTION_SIZE` are detected at a reduced scale (SIFT doubles its input for
    its first octave, so the finest keypoints of the full image are still found); positions are in the
    full image's pixels and the sub-pixel step refines them there.
    """
    equalised = cv2.createCLAHE(clipLimit=CLAHE_CLIP, tileGridSize=(CLAHE_TILES, CLAHE_TILES)).apply(image)
    scale = min(1.0, DETECTION_SIZE / max(image.shape))
    if scale < 1:
        size = (int(round(image.shape[1] * scale)), int(round(image.shape[0] * scale)))
        equalised = cv2.resize(equalised, size, interpolation=cv2.INTER_AREA)
        mask = None if mask is None else cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
    sift = cv2.SIFT_create(nfeatures=count, contrastThreshold=CONTRAST_THRESHOLD)
    found, descriptors = sift.detectAndCompute(equalised, mask)
    if descriptors is None or not found:
        return Keypoints(np.zeros((0, 2)), np.zeros((0, 128), np.float32), np.zeros(0))
    xy = (np.array([k.pt for k in found], float) + 0.5) / scale - 0.5
    return Keypoints(xy, descriptors.astype(np.float32), np.array([k.size for k in found], float) / scale)


def station_pairs(T_scene_mount: np.ndarray, ref: int, per_image: int = PAIRS_PER_IMAGE) -> list[tuple[int, int]]:
    """Station pairs ``(i, j)``, ``i < j``, to match: each with the reference and with its ``per_image``
    nearest stations by relative rotation of the camera's mount (ties by its distance), its poses in the
    points' frame ``T_scene_mount (S, 4, 4)`` (``T_base_flange`` eye-in-hand)."""
    S = len(T_scene_mount)
    angle = np.array([[rotation_difference_deg(T_scene_mount[i, :3, :3], T_scene_mount[j, :3, :3])
                       for j in range(S)] for i in range(S)])
    distance = np.linalg.norm(T_scene_mount[:, None, :3, 3] - T_scene_mount[None, :, :3, 3], axis=2)
    pairs = {(min(ref, j), max(ref, j)) for j in range(S) if j != ref}
    for i in range(S):
        order = np.lexsort((distance[i], angle[i]))
        for j in [j for j in order if j != i][:per_image]:
            pairs.add((min(i, j), max(i, j)))
    return sorted(pairs)


def match_keypoints(a: Keypoints, b: Keypoints) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(ia, ib)`` of the matches between two images that pass the ratio test and fit one
    fundamental matrix; empty when fewer than :data:`MIN_PAIR_MATCHES` do."""
    return match_pairs([a, b], [(0, 1)])[(0, 1)]


def match_pairs(keypoints: list[Keypoints], pairs: list[tuple[int, int]],
                jobs: int = 1) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
    """:func:`match_keypoints` of every pair ``(i, j)`` of ``keypoints``, on ``jobs`` threads.

    The pairs are grouped by their second image, whose FLANN index is built once for its group (building
    one costs 40 % of matching a pair); a group runs on one thread from one random seed (FLANN's trees,
    MAGSAC's samples), so the matches do not depend on ``jobs``.
    """
    groups: dict[int, list[int]] = {}
    for i, j in pairs:
        groups.setdefault(j, []).append(i)

    def match_group(j: int) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
        cv2.setRNGSeed(0)  # OpenCV's generator is the thread's own
        matcher = None
        if len(keypoints[j].xy) >= MIN_PAIR_MATCHES:
            matcher = cv2.FlannBasedMatcher({"algorithm": 1, "trees": 4}, {"checks": 16})
            matcher.add([keypoints[j].descriptors])
            matcher.train()
        return {(i, j): _verified(keypoints[i], keypoints[j], matcher) for i in groups[j]}

    with ThreadPoolExecutor(jobs) as threads:  # OpenCV's matching releases the GIL
        found = [match for group in threads.map(match_group, sorted(groups)) for match in group.items()]
    return dict(sorted(found))


def _verified(a: Keypoints, b: Keypoints, matcher) -> tuple[np.ndarray, np.ndarray]:
    """The matches of ``a`` in ``b`` (``matcher`` holds ``b``'s index, None when ``b`` has too few
    keypoints) that pass the ratio test and fit one fundamental matrix."""
    none = (np.zeros(0, int), np.zeros(0, int))
    if matcher is None or len(a.xy) < MIN_PAIR_MATCHES:
        return none
    pairs = matcher.knnMatch(a.descriptors, k=2)
    good = [m[0] for m in pairs if len(m) == 2 and m[0].distance < RATIO * m[1].distance]
    if len(good) < MIN_PAIR_MATCHES:
        return none
    ia = np.array([m.queryIdx for m in good])
    ib = np.array([m.trainIdx for m in good])
    F, inliers = cv2.findFundamentalMat(a.xy[ia], b.xy[ib], cv2.USAC_MAGSAC, EPIPOLAR_PX, 0.999, 2000)
    if F is None or inliers is None:
        return none
    keep = inliers.ravel().astype(bool)
    if keep.sum() < MIN_PAIR_MATCHES:
        return none
    return ia[keep], ib[keep]


@dataclass(frozen=True)
class TrackSet:
    """Multi-view tracks: ``keypoint (S, T)`` the keypoint index of track ``t`` in image ``s`` (-1 where
    not seen); ``conflicting`` counts the components dropped for holding two keypoints of one image."""

    keypoint: np.ndarray
    conflicting: int

    def positions(self, keypoints: list[Keypoints]) -> np.ndarray:
        """Pixels ``(S, T, 2)``, NaN where a track is not seen."""
        out = np.full((*self.keypoint.shape, 2), np.nan)
        for s, found in enumerate(keypoints):
            seen = self.keypoint[s] >= 0
            out[s, seen] = found.xy[self.keypoint[s, seen]]
        return out


def assemble_tracks(keypoints: list[Keypoints], matches: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]],
                    min_views: int = 2) -> TrackSet:
    """The tracks of the match graph seen in ``min_views`` images or more; self-contradicting ones dropped."""
    offsets = np.cumsum([0, *(len(k.xy) for k in keypoints)])
    image_of = np.repeat(np.arange(len(keypoints)), np.diff(offsets))
    a = [offsets[i] + ia for (i, _), (ia, _) in matches.items()]
    b = [offsets[j] + ib for (_, j), (_, ib) in matches.items()]
    a = np.concatenate(a) if a else np.zeros(0, int)
    b = np.concatenate(b) if b else np.zeros(0, int)
    n = int(offsets[-1])
    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    sizes = np.bincount(label, minlength=n)
    node = np.flatnonzero(sizes[label] >= min_views)
    node = node[np.argsort(label[node], kind="stable")]
    groups = np.split(node, np.flatnonzero(np.diff(label[node])) + 1) if node.size else []
    columns, conflicting = [], 0
    for group in groups:
        images = image_of[group]
        if np.unique(images).size != images.size:
            conflicting += 1
            continue
        column = np.full(len(keypoints), -1)
        column[images] = group - offsets[images]
        columns.append(column)
    keypoint = np.array(columns, int).T if columns else np.zeros((len(keypoints), 0), int)
    return TrackSet(keypoint, conflicting)
