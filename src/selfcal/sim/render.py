"""A renderer of eye-in-hand image sequences: planar textured cards seen through a distorted pinhole camera.

Each output pixel is supersampled ``S x S`` times; each sample's ray (through the lens distortion, computed
once per camera) is intersected with every card, the nearest hit samples the card's texture, misses see
the background. The samples are averaged (anti-aliasing), then the image is blurred and noised. A scene
is a list of :class:`Card`; :func:`sticker_cards` puts a small circle or cross card at every point of a
:class:`~selfcal.sim.world.World` (a non-planar scene), :func:`board_card` makes a chessboard.

This module uses OpenCV for drawing and resampling; the simulation maths of :mod:`selfcal.sim.world` does
not.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from selfcal.camera import Distortion, distortion_vector, pixels_to_normalized, project, undistort_pixels
from selfcal.errors import InputError
from selfcal.geometry import invert_transform
from selfcal.io.images import write_image
from selfcal.sim.scenes import FEATURES
from selfcal.sim.fixed_camera import FixedCameraWorld
from selfcal.sim.world import World



@dataclass(frozen=True)
class Card:
    """A flat textured rectangle in the base frame.

    Attributes
    ----------
    T_base_card : numpy.ndarray, shape (4, 4)
        Card frame: the texture's x (columns) and y (rows) axes span the card, z is its normal; the origin
        is the texture's top-left corner.
    size_mm : tuple of float
        ``(width, height)`` of the card.
    texture : numpy.ndarray, shape (H, W)
        Intensities in [0, 1]; texel ``(i, j)`` covers card coordinates ``[j, j + 1] * width / W`` by
        ``[i, i + 1] * height / H``.
    """

    T_base_card: np.ndarray
    size_mm: tuple[float, float]
    texture: np.ndarray


def _texture_canvas(size_mm, texels_per_mm, value):
    width, height = size_mm
    return np.full((int(round(height * texels_per_mm)), int(round(width * texels_per_mm))), value, np.float32)


def feature_texture(feature: str, size_mm: float, *, texels_per_mm: float = 20.0, dark: bool = True) -> np.ndarray:
    """A square card texture with one feature at its centre: a filled circle, a ring or a cross (checker)."""
    if feature not in FEATURES:
        raise InputError(f"unknown feature {feature!r}; use one of {', '.join(FEATURES)}")
    ink, paper = (0.1, 0.9) if dark else (0.9, 0.1)
    texture = _texture_canvas((size_mm, size_mm), texels_per_mm, paper)
    n = texture.shape[0]
    shift = 4  # sub-texel drawing precision
    # OpenCV draws in texel-index coordinates (texel i is centred on i); the card centre is texel n/2 - 0.5.
    centre = (int(round((n / 2 - 0.5) * (1 << shift))),) * 2
    if feature in ("circles", "rings"):
        radius = int(round(0.35 * n * (1 << shift)))
        cv2.circle(texture, centre, radius, ink, -1, cv2.LINE_AA, shift)
        if feature == "rings":
            cv2.circle(texture, centre, int(round(0.2 * n * (1 << shift))), paper, -1, cv2.LINE_AA, shift)
    else:  # a 2 x 2 checker over 70 % of the card, with a paper margin
        half, quarter = n // 2, int(round(0.35 * n))
        texture[half - quarter:half, half - quarter:half] = ink
        texture[half:half + quarter, half:half + quarter] = ink
    return texture


def chessboard_texture(cols: int, rows: int, square_mm: float, *, texels_per_mm: float = 4.0,
                       margin_squares: float = 0.5) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:
    """A chessboard with ``cols x rows`` inner corners and a white margin.

    Returns the texture, the card size in mm and the inner corners in card coordinates ``(cols * rows, 2)``
    (row-major, as OpenCV orders them).
    """
    squares_x, squares_y = cols + 1, rows + 1
    size = ((squares_x + 2 * margin_squares) * square_mm, (squares_y + 2 * margin_squares) * square_mm)
    texture = _texture_canvas(size, texels_per_mm, 0.9)
    px = square_mm * texels_per_mm
    m = margin_squares * px
    for i in range(squares_y):
        for j in range(squares_x):
            if (i + j) % 2 == 0:
                texture[int(round(m + i * px)):int(round(m + (i + 1) * px)),
                        int(round(m + j * px)):int(round(m + (j + 1) * px))] = 0.1
    grid = np.mgrid[1:rows + 1, 1:cols + 1].reshape(2, -1).T[:, ::-1]
    corners = (grid + margin_squares) * square_mm
    return texture, size, corners


def dot_grid_texture(cols: int, rows: int, pitch_mm: float, *, bright: bool = True, texels_per_mm: float = 8.0,
                     diameter: float = 0.5) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:
    """A circle grid: ``cols x rows`` filled dots ``diameter`` pitches wide, bright on a dark card (or dark on a
    bright one), with a margin of one pitch.

    Returns the texture, the card size in mm and the dot centres in card coordinates ``(cols * rows, 2)``
    (row-major).
    """
    ink, paper = (0.9, 0.1) if bright else (0.1, 0.9)
    size = ((cols + 1) * pitch_mm, (rows + 1) * pitch_mm)
    texture = _texture_canvas(size, texels_per_mm, paper)
    centres = (np.mgrid[1:rows + 1, 1:cols + 1].reshape(2, -1).T[:, ::-1]) * pitch_mm
    shift = 4  # sub-texel drawing precision; texel i is centred on card coordinate (i + 0.5) / texels_per_mm
    radius = int(round(diameter / 2 * pitch_mm * texels_per_mm * (1 << shift)))
    for x, y in centres * texels_per_mm - 0.5:
        cv2.circle(texture, (int(round(x * (1 << shift))), int(round(y * (1 << shift)))), radius, ink, -1,
                   cv2.LINE_AA, shift)
    return texture, size, centres


def _look_at(origin: np.ndarray, normal_towards: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    z = -normal_towards / np.linalg.norm(normal_towards)  # card z points away from the viewer
    x = np.cross(up_hint, z)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = origin
    return T


def sticker_cards(world: World, feature: str, *, size_mm: float = 20.0, dark: bool = True) -> list[Card]:
    """A square card centred on every point of ``world``, facing the reference camera.

    Its image axes follow the reference camera's, so the texture appears upright in the reference view.
    The feature's centre is exactly the world point.
    """
    T_scene_camera = world.T_scene_camera[0]
    camera_centre = T_scene_camera[:3, 3]
    camera_x, camera_y = T_scene_camera[:3, 0], T_scene_camera[:3, 1]
    texture = feature_texture(feature, size_mm, dark=dark)
    cards = []
    for p in world.points_scene:
        T = _look_at(p, camera_centre - p, -camera_y)
        if T[:3, 0] @ camera_x < 0:  # keep the texture's x axis along the camera's x axis
            T[:3, :2] *= -1
        T[:3, 3] = p - T[:3, :2] @ np.array([size_mm / 2, size_mm / 2])
        cards.append(Card(T, (size_mm, size_mm), texture))
    return cards


def board_card(T_base_card: np.ndarray, cols: int, rows: int, square_mm: float) -> tuple[Card, np.ndarray]:
    """A chessboard card and its inner corners in the base frame ``(cols * rows, 3)``."""
    texture, size, corners = chessboard_texture(cols, rows, square_mm)
    points = corners @ T_base_card[:3, :2].T + T_base_card[:3, 3]
    return Card(T_base_card, size, texture), points


def dot_grid_card(T_base_card: np.ndarray, cols: int, rows: int, pitch_mm: float, *,
                  bright: bool = True) -> tuple[Card, np.ndarray]:
    """A circle-grid card (:func:`dot_grid_texture`) and its dot centres in the base frame ``(cols * rows, 3)``."""
    texture, size, centres = dot_grid_texture(cols, rows, pitch_mm, bright=bright)
    points = centres @ T_base_card[:3, :2].T + T_base_card[:3, 3]
    return Card(T_base_card, size, texture), points


def board_on_points(world: World, cols: int, rows: int, square_mm: float) -> tuple[Card, np.ndarray]:
    """A chessboard centred on the world's points, facing the reference camera (its x along the camera's x),
    and its inner corners ``(cols * rows, 3)``, both in the frame the world's points are fixed in (the flange frame
    of an eye-to-hand world: a board on the gripper where the marks are)."""
    T_scene_camera = world.T_scene_camera[0]
    centre = world.points_scene.mean(axis=0)
    T = _look_at(centre, T_scene_camera[:3, 3] - centre, -T_scene_camera[:3, 1])
    if T[:3, 0] @ T_scene_camera[:3, 0] < 0:
        T[:3, :2] *= -1
    width, height = (cols + 2) * square_mm, (rows + 2) * square_mm  # chessboard_texture's card, half-square margins
    T[:3, 3] = centre - T[:3, :2] @ np.array([width / 2, height / 2])
    return board_card(T, cols, rows, square_mm)


def background_card(world: World, rng: np.random.Generator, *, distance_factor: float = 1.6,
                    size_factor: float = 3.0, texels: int = 1024) -> Card:
    """A large card with a smooth random texture behind the scene, facing the reference camera.

    It sits ``distance_factor`` times the points' mean depth away and is ``size_factor`` times that depth
    across, so it fills the view of every station; its texture moves with the scene like a real wall.
    """
    T_scene_camera = world.T_scene_camera[0]
    centre = T_scene_camera[:3, 3]
    axis = T_scene_camera[:3, 2]
    depth = float(np.mean((world.points_scene - centre) @ axis))
    size = size_factor * depth * distance_factor
    origin = centre + axis * depth * distance_factor
    T = _look_at(origin, -axis, -T_scene_camera[:3, 1])
    T[:3, 3] = origin - T[:3, :2] @ np.array([size / 2, size / 2])
    return Card(T, (size, size), background_texture((texels, texels), rng))


def gripper_card(world: FixedCameraWorld, rng: np.random.Generator, *, behind_mm: float = 30.0,
                 texels: int = 512) -> Card:
    """A textured plate just behind the marks of an eye-to-hand world (fixed to the flange, like the gripper the
    marks are on), facing the reference camera and wide enough to hold every mark; in the flange frame."""
    T_scene_camera = world.T_scene_camera[0]
    centre, axis = T_scene_camera[:3, 3], T_scene_camera[:3, 2]
    offsets = world.points_scene - centre
    depth = float((offsets @ axis).max()) + behind_mm
    lateral = offsets - np.outer(offsets @ axis, axis)
    middle = centre + lateral.mean(axis=0) + axis * depth
    size = 2.0 * float(np.linalg.norm(lateral - lateral.mean(axis=0), axis=1).max()) * 1.5 + 100.0
    T = _look_at(middle, -axis, -T_scene_camera[:3, 1])
    T[:3, 3] = middle - T[:3, :2] @ np.array([size / 2, size / 2])
    return Card(T, (size, size), background_texture((texels, texels), rng, contrast=0.25))


def background_texture(shape: tuple[int, int], rng: np.random.Generator, *, contrast: float = 0.15) -> np.ndarray:
    """A smooth random texture (sum of blurred noise at several scales), mean 0.5."""
    height, width = shape
    texture = np.zeros(shape, np.float32)
    for scale, weight in ((8, 0.3), (32, 0.6), (128, 1.0)):
        coarse = rng.normal(0, 1, (max(2, height // scale), max(2, width // scale))).astype(np.float32)
        texture += weight * cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    texture /= max(texture.std(), 1e-6)
    return np.clip(0.5 + contrast * texture, 0, 1)


#: The coarse ray grid of a card's footprint search.
FOOTPRINT_STEP = 8
#: Supersampled rows drawn at a time.
RENDER_BAND_ROWS = 128


class Renderer:
    """Renders cards for one camera (intrinsics, distortion, image size) at any camera pose."""

    def __init__(self, K: np.ndarray, image_size: tuple[int, int], *, distortion: dict | None = None,
                 supersample: int = 3):
        self.K = np.asarray(K, dtype=float)
        self.image_size = image_size
        self.supersample = supersample
        width, height = image_size
        # Exact rays through the pixel centres, bilinearly interpolated to the sub-samples (cv2.resize maps
        # sample centres exactly: (i + 0.5) / s - 0.5); the ray field is smooth, so the error is negligible.
        grid = np.stack(np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float)), axis=-1)
        ideal = undistort_pixels(self.K, distortion_vector(distortion), grid)
        rays = pixels_to_normalized(self.K, ideal).astype(np.float32)
        self.rays = cv2.resize(rays, (width * supersample, height * supersample),
                               interpolation=cv2.INTER_LINEAR)  # (H*s, W*s, 2), z = 1

    def _footprint(self, card: Card, T_camera_base: np.ndarray) -> tuple[slice, slice] | None:
        """The supersampled rows and columns where a card can appear (its corners' pixels plus a margin)."""
        w_mm, h_mm = card.size_mm
        corners = np.array([[0, 0, 0, 1], [w_mm, 0, 0, 1], [0, h_mm, 0, 1], [w_mm, h_mm, 0, 1]], float)
        p = (T_camera_base @ card.T_base_card @ corners.T).T[:, :3]
        if np.any(p[:, 2] <= 0):
            return slice(None), slice(None)  # the card crosses the camera plane: test every ray
        xy = p[:, :2] / p[:, 2:3]
        # The rays are monotonic in x along rows and in y along columns for ordinary lenses.
        margin = 0.02 * (xy.max(axis=0) - xy.min(axis=0)).max() + 1e-6
        lo, hi = xy.min(axis=0) - margin, xy.max(axis=0) + margin
        # Searched on every FOOTPRINT_STEP-th ray first (a ninth of the work of a full search per card), widened by
        # one step; a card between the coarse rays is searched on all of them.
        step = FOOTPRINT_STEP
        for stride in (step, 1):
            rays = self.rays[::stride, ::stride]
            x, y = rays[..., 0], rays[..., 1]
            inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
            rows, cols = np.any(inside, axis=1), np.any(inside, axis=0)
            if rows.any():
                r, c = np.flatnonzero(rows) * stride, np.flatnonzero(cols) * stride
                pad = stride if stride > 1 else 0
                return (slice(max(r[0] - pad, 0), r[-1] + pad + 1), slice(max(c[0] - pad, 0), c[-1] + pad + 1))
        return None

    def _draw(self, card: Card, T: np.ndarray, window: tuple[slice, slice], samples: np.ndarray,
              depth: np.ndarray) -> None:
        """Draw ``card``, whose frame is ``T`` in the camera's, into the supersampled ``samples`` and ``depth``
        (both ``(H*s, W*s)``) within ``window``, where it is nearer than what is drawn there already."""
        x, y = self.rays[window + (0,)], self.rays[window + (1,)]
        normal, origin = T[:3, 2], T[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (normal @ origin) / (normal[0] * x + normal[1] * y + normal[2])  # hit depth (rays: z = 1)
        dx, dy, dz = x * t - origin[0], y * t - origin[1], t - origin[2]
        a = T[0, 0] * dx + T[1, 0] * dy + T[2, 0] * dz
        b = T[0, 1] * dx + T[1, 1] * dy + T[2, 1] * dz
        w_mm, h_mm = card.size_mm
        inside = (t > 0) & (t < depth[window]) & (a >= 0) & (a < w_mm) & (b >= 0) & (b < h_mm)
        if not inside.any():
            return
        tex_h, tex_w = card.texture.shape
        map_x = (a * (tex_w / w_mm) - 0.5).astype(np.float32)
        map_y = (b * (tex_h / h_mm) - 0.5).astype(np.float32)
        sampled = cv2.remap(card.texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        samples[window] = np.where(inside, sampled, samples[window])
        depth[window] = np.where(inside, t, depth[window])

    def render(self, cards: list[Card], T_base_camera: np.ndarray, *, blur_px: float = 0.0,
               noise: float = 0.0, background: np.ndarray | float = 0.5,
               rng: np.random.Generator | None = None) -> np.ndarray:
        """An 8-bit grayscale image of the cards seen from ``T_base_camera``.

        Parameters
        ----------
        cards : list of Card
        T_base_camera : numpy.ndarray, shape (4, 4)
        blur_px : float
            Standard deviation of a Gaussian blur in output pixels (optics, focus).
        noise : float
            Standard deviation of Gaussian noise in gray levels (0-255).
        background : numpy.ndarray or float
            A background image of the output size in [0, 1], or a constant.
        rng : numpy.random.Generator
            Needed when ``noise`` > 0.
        """
        width, height = self.image_size
        shape = self.rays.shape[:2]
        depth = np.full(shape, np.inf, np.float32)
        samples = np.zeros(shape, np.float32)
        T_camera_base = np.linalg.inv(T_base_camera)
        for card in cards:
            window = self._footprint(card, T_camera_base)
            if window is None:
                continue
            rows, cols = window
            start, stop, _ = rows.indices(shape[0])
            # In bands of rows: each band's temporaries stay below glibc's mmap threshold, so they are reused
            # instead of being mapped and faulted in afresh for every operation (most of the time otherwise).
            T_camera_card = T_camera_base @ card.T_base_card
            for band in range(start, stop, RENDER_BAND_ROWS):
                self._draw(card, T_camera_card, (slice(band, min(band + RENDER_BAND_ROWS, stop)), cols),
                           samples, depth)
        image = cv2.resize(samples, (width, height), interpolation=cv2.INTER_AREA)
        covered = cv2.resize(np.isfinite(depth).astype(np.float32), (width, height), interpolation=cv2.INTER_AREA)
        image = image + (1.0 - covered) * (background if np.isscalar(background) else np.asarray(background))
        if blur_px > 0:
            image = cv2.GaussianBlur(image, (0, 0), blur_px)
        image = image * 255.0
        if noise > 0:
            if rng is None:
                raise InputError("noise needs an explicit numpy.random.Generator")
            image = image + rng.normal(0, noise, image.shape)
        return np.clip(np.round(image), 0, 255).astype(np.uint8)


def project_world_points(world: World | FixedCameraWorld, points_scene: np.ndarray) -> np.ndarray:
    """True (distorted) pixel positions ``(S, N, 2)`` of points in the world's scene frame (where its points are
    fixed) through the world's camera."""
    T_camera_scene = invert_transform(world.T_scene_camera)
    return project(world.K, Distortion.from_dict(world.distortion), T_camera_scene, points_scene)


def render_world(world: World | FixedCameraWorld, folder, *, feature: str = "rings", sticker_mm: float = 30.0,
                 blur_px: float = 0.7, noise: float = 1.0, supersample: int = 3, rng: np.random.Generator,
                 cards: list[Card] | None = None, image_format: str = "png") -> list:
    """Render every station of ``world``: by default a sticker at each point and a textured wall behind.

    Cards are in the frame the world's points are fixed in. An eye-to-hand world
    (:class:`~selfcal.sim.fixed_camera.FixedCameraWorld`) has its stickers on a textured gripper plate fixed to
    the flange (``cards`` then in the flange frame), and the wall behind fixed in the cell: the same background
    image at every station.

    Writes ``<folder>/<station>.<image_format>`` (8-bit grayscale; ``png``, or ``jpg`` at quality 90, a third
    of the size) and returns the paths, in station order.
    """
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    background = 0.5
    if isinstance(world, FixedCameraWorld):
        background = background_texture(world.image_size[::-1], rng)
        if cards is None:
            cards = sticker_cards(world, feature, size_mm=sticker_mm) + [gripper_card(world, rng)]
    elif cards is None:
        cards = sticker_cards(world, feature, size_mm=sticker_mm) + [background_card(world, rng)]
    renderer = Renderer(world.K, world.image_size, distortion=world.distortion, supersample=supersample)
    paths = []
    for name, T_scene_camera in zip(world.names, world.T_scene_camera):
        image = renderer.render(cards, T_scene_camera, blur_px=blur_px, noise=noise, rng=rng,
                                background=background)
        path = folder / f"{name}.{image_format}"
        write_image(path, image, (cv2.IMWRITE_JPEG_QUALITY, 90) if image_format == "jpg" else ())
        paths.append(path)
    return paths
