"""The reprojection model that refinement and the Cramér-Rao bound share, with its analytic Jacobian.

The camera is fixed in its *mount* frame and the points in the *scene* frame: the flange and the base frame for
an eye-in-hand camera, the base and the flange frame for an eye-to-hand one (:class:`~selfcal.session.Setup`).
The model holds the recorded flange poses ``T_base_flange``; the setup says which way they map the scene frame
to the mount frame, and the robot's pose noise stays on the recorded poses either way.

Unknowns, in this order in the parameter vector ``x``:

* intrinsics ``fu, fv, [skew], u0, v0`` (pixels; skew only when free);
* distortion coefficients of the chosen model (a subset of OpenCV's ``k1, k2, p1, p2``);
* the hand-eye rotation as a rotation vector ``omega`` (radians) about the axes of the camera frame:
  ``R_mount_camera = R_mount_camera0 @ exp(omega)``, ``R_mount_camera0`` a fixed starting rotation;
* the hand-eye translation ``t_mount_camera`` (the camera's position in the mount frame, session length unit);
* every point in the scene frame (3 each);
* with robot pose noise, a correction of every station's recorded flange pose: a rotation vector
  ``delta_theta`` in the flange frame and a translation ``delta_t`` in the base frame,
  ``T_base_flange_true = [R_base_flange_measured exp(delta_theta), t_measured + delta_t]``, each with a
  Gaussian prior.

For a point ``P`` seen at station ``j``: ``p_mount = T_mount_scene_j P`` (eye-in-hand
``R_flange_base_j (P - t_base_flange_j)``, eye-to-hand ``R_base_flange_j P + t_base_flange_j``),
``p_camera = R_mount_camera^T (p_mount - t_mount_camera)``, ``(x, y) = p_camera[:2] / p_camera[2]``,
distortion (OpenCV's model), ``u = fu x_d + skew y_d + u0``, ``v = fv y_d + v0``. Residuals are (predicted -
observed) / ``pixel_noise``, then the pose priors ``delta / sigma``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal.camera import (COEFFICIENT_NAMES, Distortion, DistortionModel, distort_normalized, distortion_jacobian,
                            normalized_to_pixels)
from selfcal.geometry import exp_so3, left_jacobian, log_so3, make_transform, skew_matrix
from selfcal.noise import NoiseModel
from selfcal.session import Setup


@dataclass(frozen=True)
class ModelSpec:
    """Which parameters are free, and the noise the residuals are weighted with.

    Attributes
    ----------
    skew : bool
        Whether the skew is estimated (else fixed at 0).
    distortion : DistortionModel
        Which distortion coefficients are free.
    pixel_noise_px : float
        Expected standard deviation of the image points (weights the residuals).
    robot_noise : tuple of float or None
        ``(position sigma in the session length unit, rotation sigma in radians)`` of every recorded
        flange pose, or None to treat the poses as exact (:meth:`of` converts a
        :class:`~selfcal.noise.RobotNoise`).
    setup : Setup
        Where the camera is mounted: which frames are the mount and the scene (the module docstring).
    free_lens, free_mount : bool
        Whether the intrinsics and distortion, and the hand-eye transform, are estimated; a fixed part is given
        to the model (:class:`Fixed`): a stored calibration checked against a new session.
    """

    skew: bool = False
    distortion: DistortionModel = DistortionModel.NONE
    pixel_noise_px: float = 1.0
    robot_noise: tuple[float, float] | None = None
    setup: Setup = Setup.EYE_IN_HAND
    free_lens: bool = True
    free_mount: bool = True

    @classmethod
    def of(cls, noise: NoiseModel, length_unit: str, *, skew: bool = False,
           distortion: DistortionModel | str = DistortionModel.NONE, setup: Setup = Setup.EYE_IN_HAND) -> ModelSpec:
        """The model weighted with ``noise``, its robot noise converted once to ``length_unit`` and radians."""
        if noise.estimated:
            raise ValueError("a model is weighted with a stated noise; selfcal.solvers.refined.noise estimates it")
        robot = None if noise.robot is None else noise.robot.sigmas(length_unit)
        return cls(skew=skew, distortion=DistortionModel.parse(distortion), pixel_noise_px=noise.pixel_px,
                   robot_noise=robot, setup=Setup(setup))

    @property
    def intrinsic_names(self) -> tuple[str, ...]:
        if not self.free_lens:
            return ()
        return ("fu", "fv", "skew", "u0", "v0") if self.skew else ("fu", "fv", "u0", "v0")

    @property
    def distortion_names(self) -> tuple[str, ...]:
        return DistortionModel(self.distortion).names if self.free_lens else ()

    @property
    def calibration_names(self) -> tuple[str, ...]:
        """Names of the calibration parameters (everything but points and pose corrections)."""
        mount = ("rotation_x", "rotation_y", "rotation_z", "translation_x", "translation_y", "translation_z")
        return (*self.intrinsic_names, *self.distortion_names, *(mount if self.free_mount else ()))


@dataclass(frozen=True)
class Fixed:
    """The parts of a calibration a model holds fixed (:attr:`ModelSpec.free_lens`, :attr:`ModelSpec.free_mount`).

    Attributes
    ----------
    K : numpy.ndarray or None, shape (3, 3)
    distortion : Distortion or None
    T_mount_camera : numpy.ndarray or None, shape (4, 4)
    """

    K: np.ndarray | None = None
    distortion: Distortion | None = None
    T_mount_camera: np.ndarray | None = None


@dataclass(frozen=True)
class JacobianBlocks:
    """The Jacobian of the whitened residuals by blocks (:meth:`ReprojectionModel.jacobian_blocks`).

    Attributes
    ----------
    calibration : numpy.ndarray, shape (M, 2, n_calibration)
        Each observation's two pixel rows with respect to the calibration parameters.
    point : numpy.ndarray, shape (M, 2, 3)
        ... with respect to its point.
    pose : numpy.ndarray or None, shape (M, 2, 6)
        ... with respect to its station's pose correction (with robot noise).
    prior : numpy.ndarray or None, shape (6,)
        The diagonal of the pose priors' rows (the same for every station).
    """

    calibration: np.ndarray
    point: np.ndarray
    pose: np.ndarray | None
    prior: np.ndarray | None


@dataclass(frozen=True)
class NormalBlocks:
    """``J^T W J`` and ``J^T W r`` by blocks: the camera side ``c`` (calibration, then pose corrections) and
    the points ``p``, each point coupled to the camera side only.

    Attributes
    ----------
    U : numpy.ndarray, shape (C, C)
    W : numpy.ndarray, shape (N, C, 3)
        Each point's coupling block.
    V : numpy.ndarray, shape (N, 3, 3)
        Each point's own block.
    g_camera : numpy.ndarray, shape (C,)
    g_point : numpy.ndarray, shape (N, 3)
    n_calibration : int
        The first ``n_calibration`` camera-side parameters are the calibration.
    """

    U: np.ndarray
    W: np.ndarray
    V: np.ndarray
    g_camera: np.ndarray
    g_point: np.ndarray
    n_calibration: int


@dataclass(frozen=True)
class Observations:
    """Image observations for the model.

    Attributes
    ----------
    station : numpy.ndarray of int, shape (M,)
    point : numpy.ndarray of int, shape (M,)
    uv : numpy.ndarray, shape (M, 2)
        Observed pixels.
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        Recorded flange poses (whatever the setup).
    n_points : int
    """

    station: np.ndarray
    point: np.ndarray
    uv: np.ndarray
    T_base_flange: np.ndarray
    n_points: int

    @classmethod
    def from_points(cls, points_px: np.ndarray, T_base_flange: np.ndarray) -> Observations:
        """Every finite entry of ``points_px (S, N, 2)``."""
        station, point = np.nonzero(np.all(np.isfinite(points_px), axis=-1))
        return cls(station, point, points_px[station, point], np.asarray(T_base_flange), points_px.shape[1])


class ReprojectionModel:
    """Residuals and analytic Jacobian of the reprojection error (see the module docstring)."""

    def __init__(self, spec: ModelSpec, observations: Observations, R_mount_camera0: np.ndarray,
                 fixed: Fixed = Fixed()):
        self.spec = spec
        self.obs = observations
        self.R_mount_camera0 = np.asarray(R_mount_camera0, dtype=float)
        self.fixed = fixed
        n_int, n_dist = len(spec.intrinsic_names), len(spec.distortion_names)
        n_mount = 3 if spec.free_mount else 0
        self.n_stations = observations.T_base_flange.shape[0]
        # the sums by point and by station of every normal_blocks call
        self._by_point = _Groups(observations.point, observations.n_points)
        self._by_station = _Groups(observations.station, self.n_stations)
        self._last: tuple | None = None  # (x, what _evaluate found there)
        start = 0
        self.s_intrinsics = slice(start, start + n_int)
        start += n_int
        self.s_distortion = slice(start, start + n_dist)
        start += n_dist
        self.s_rotation = slice(start, start + n_mount)
        self.s_translation = slice(start + n_mount, start + 2 * n_mount)
        start += 2 * n_mount
        self.n_calibration = start
        self.s_points = slice(start, start + 3 * observations.n_points)
        start += 3 * observations.n_points
        n_pose = 6 * self.n_stations if spec.robot_noise else 0
        self.s_poses = slice(start, start + n_pose)
        self.size = start + n_pose
        self.n_residuals = 2 * len(observations.station) + n_pose

    # -- packing ---------------------------------------------------------------------------------------
    def pack(self, K: np.ndarray, distortion: Distortion, T_mount_camera: np.ndarray,
             points_scene: np.ndarray, pose_corrections: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector for a calibration, points ``(N, 3)`` and corrections ``(S, 6)``."""
        x = np.zeros(self.size)
        intrinsics = {"fu": K[0, 0], "fv": K[1, 1], "skew": K[0, 1], "u0": K[0, 2], "v0": K[1, 2]}
        x[self.s_intrinsics] = [intrinsics[n] for n in self.spec.intrinsic_names]
        x[self.s_distortion] = [getattr(distortion, n) for n in self.spec.distortion_names]
        if self.spec.free_mount:
            x[self.s_rotation] = log_so3(self.R_mount_camera0.T @ T_mount_camera[:3, :3])
            x[self.s_translation] = T_mount_camera[:3, 3]
        x[self.s_points] = np.asarray(points_scene, dtype=float).ravel()
        if self.spec.robot_noise and pose_corrections is not None:
            x[self.s_poses] = np.asarray(pose_corrections).ravel()
        return x

    def K(self, x: np.ndarray) -> np.ndarray:
        if not self.spec.free_lens:
            return self.fixed.K
        values = dict(zip(self.spec.intrinsic_names, x[self.s_intrinsics]))
        return np.array([[values["fu"], values.get("skew", 0.0), values["u0"]],
                         [0.0, values["fv"], values["v0"]], [0.0, 0.0, 1.0]])

    def distortion(self, x: np.ndarray) -> Distortion:
        if not self.spec.free_lens:
            return self.fixed.distortion
        return Distortion.from_dict(dict(zip(self.spec.distortion_names, x[self.s_distortion])),
                                    self.spec.distortion)

    def distortion_vector(self, x: np.ndarray) -> np.ndarray:
        """OpenCV's ``[k1, k2, p1, p2]`` at ``x`` (0 for the coefficients the model fixes)."""
        if not self.spec.free_lens:
            return self.fixed.distortion.vector
        vector = np.zeros(4)
        vector[[COEFFICIENT_NAMES.index(n) for n in self.spec.distortion_names]] = x[self.s_distortion]
        return vector

    def T_mount_camera(self, x: np.ndarray) -> np.ndarray:
        """The camera's pose in the mount frame (``T_flange_camera`` or ``T_base_camera``)."""
        if not self.spec.free_mount:
            return self.fixed.T_mount_camera
        return make_transform(self.R_mount_camera0 @ exp_so3(x[self.s_rotation]), x[self.s_translation])

    def points(self, x: np.ndarray) -> np.ndarray:
        return x[self.s_points].reshape(-1, 3)

    def pose_corrections(self, x: np.ndarray) -> np.ndarray:
        if not self.spec.robot_noise:
            return np.zeros((self.n_stations, 6))
        return x[self.s_poses].reshape(-1, 6)

    def camera_side(self) -> np.ndarray:
        """Indices into ``x`` of the camera side of :class:`NormalBlocks`: calibration, then pose corrections."""
        return np.concatenate([np.arange(self.n_calibration), np.arange(self.s_poses.start, self.s_poses.stop)])

    # -- model -----------------------------------------------------------------------------------------
    def _forward(self, x: np.ndarray):
        obs = self.obs
        corrections = self.pose_corrections(x)
        P = self.points(x)[obs.point]
        if self.spec.setup == Setup.EYE_TO_HAND:
            # the corrected recorded pose maps the scene (the flange) to the mount (the base):
            # p_mount = R_base_flange exp(dtheta) P + t_base_flange + dt
            R_mount_scene = obs.T_base_flange[:, :3, :3] @ exp_so3(corrections[:, :3])
            p_mount = (np.einsum("mij,mj->mi", R_mount_scene[obs.station], P)
                       + (obs.T_base_flange[:, :3, 3] + corrections[:, 3:])[obs.station])
        else:
            # its inverse maps the scene (the base) to the mount (the flange)
            t_base_flange = obs.T_base_flange[:, :3, 3] + corrections[:, 3:]
            E = exp_so3(-corrections[:, :3])  # R_flange_base (corrected) = E R_base_flange_measured^T
            R_mount_scene = E @ np.swapaxes(obs.T_base_flange[:, :3, :3], 1, 2)
            p_mount = np.einsum("mij,mj->mi", R_mount_scene[obs.station], P - t_base_flange[obs.station])
        if self.spec.free_mount:
            R_camera_mount = exp_so3(-x[self.s_rotation]) @ self.R_mount_camera0.T
            t_mount_camera = x[self.s_translation]
        else:
            R_camera_mount, t_mount_camera = self.fixed.T_mount_camera[:3, :3].T, self.fixed.T_mount_camera[:3, 3]
        p_camera = (p_mount - t_mount_camera) @ R_camera_mount.T
        z = p_camera[:, 2]
        xy = p_camera[:, :2] / z[:, None]
        return corrections, R_mount_scene, p_mount, R_camera_mount, p_camera, z, xy

    def project(self, x: np.ndarray) -> np.ndarray:
        """Predicted pixels ``(M, 2)`` of every observation."""
        return self._evaluate(x)[1][0].copy()

    def _evaluate(self, x: np.ndarray):
        """:meth:`_forward` and :meth:`_pixels` at ``x``, kept for the last ``x``: Levenberg-Marquardt takes the
        Jacobian where it has just taken the residuals."""
        last = self._last
        if last is not None and np.array_equal(last[0], x):
            return last[1]
        x = np.array(x, dtype=float)  # what is kept holds views of x: of a copy, which no caller can change
        forward = self._forward(x)
        evaluated = forward, self._pixels(x, forward[-1])
        self._last = (x, evaluated)
        return evaluated

    def _pixels(self, x, xy):
        K = self.K(x)
        distorted = distort_normalized(xy, self.distortion_vector(x))
        return normalized_to_pixels(K, distorted), distorted, K

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """Whitened residuals ``(n_residuals,)``: pixels first, then the pose priors."""
        (corrections, *_), (uv, *_) = self._evaluate(x)
        pixel = ((uv - self.obs.uv) / self.spec.pixel_noise_px).ravel()
        if not self.spec.robot_noise:
            return pixel
        sigma_t, sigma_r = self.spec.robot_noise
        prior = (corrections / np.array([sigma_r] * 3 + [sigma_t] * 3)).ravel()
        return np.concatenate([pixel, prior])

    def pixel_residuals(self, x: np.ndarray) -> np.ndarray:
        """Unwhitened pixel residuals ``(M, 2)``, predicted minus observed."""
        return self.project(x) - self.obs.uv

    def jacobian_blocks(self, x: np.ndarray) -> JacobianBlocks:
        """The analytic Jacobian of :meth:`residuals` by blocks: what each observation's two pixel rows
        depend on (the calibration, its point, its station's pose correction), then the pose priors."""
        obs, spec = self.obs, self.spec
        forward, (_, distorted, K) = self._evaluate(x)
        corrections, R_mount_scene, p_mount, R_camera_mount, p_camera, z, xy = forward
        coefficients = self.distortion_vector(x)
        px, py = xy[:, 0], xy[:, 1]
        r2 = px * px + py * py
        xd, yd = distorted[:, 0], distorted[:, 1]
        M = len(obs.station)
        fu, skew, fv = K[0, 0], K[0, 1], K[1, 1]
        J_calibration = np.zeros((M, 2, self.n_calibration))

        # intrinsics
        columns = dict(zip(spec.intrinsic_names, range(self.s_intrinsics.start, self.s_intrinsics.stop)))
        if columns:
            J_calibration[:, 0, columns["fu"]] = xd
            J_calibration[:, 1, columns["fv"]] = yd
            J_calibration[:, 0, columns["u0"]] = 1.0
            J_calibration[:, 1, columns["v0"]] = 1.0
        if "skew" in columns:
            J_calibration[:, 0, columns["skew"]] = yd

        # distortion coefficients: d(xd, yd)/dk then through [[fu, skew], [0, fv]]
        d_dist = {"k1": (px * r2, py * r2), "k2": (px * r2 * r2, py * r2 * r2),
                  "p1": (2 * px * py, r2 + 2 * py * py), "p2": (r2 + 2 * px * px, 2 * px * py)}
        for column, name in zip(range(self.s_distortion.start, self.s_distortion.stop), spec.distortion_names):
            dxd, dyd = d_dist[name]
            J_calibration[:, 0, column] = fu * dxd + skew * dyd
            J_calibration[:, 1, column] = fv * dyd

        # pixels with respect to the camera-frame point
        D = distortion_jacobian(xy, coefficients)  # d(xd, yd) / d(x, y)
        A = np.array([[fu, skew], [0.0, fv]])
        P_xy = np.zeros((M, 2, 3))  # d(x, y) / dp_camera
        P_xy[:, 0, 0] = 1.0 / z
        P_xy[:, 1, 1] = 1.0 / z
        P_xy[:, 0, 2] = -xy[:, 0] / z
        P_xy[:, 1, 2] = -xy[:, 1] / z
        G = (A @ D) @ P_xy  # d(u, v) / dp_camera, (M, 2, 3)

        if spec.free_mount:
            omega = x[self.s_rotation]
            J_calibration[:, :, self.s_rotation] = G @ (skew_matrix(p_camera) @ left_jacobian(-omega))
            J_calibration[:, :, self.s_translation] = G @ (-R_camera_mount)
        G_m = G @ R_camera_mount  # d(u, v) / dp_mount
        R_mount_scene_obs = R_mount_scene[obs.station]
        J_point = G_m @ R_mount_scene_obs
        J_pose = prior = None
        if spec.robot_noise:
            jacobian_dtheta = left_jacobian(-corrections[:, :3])[obs.station]  # by station, then observation
            if spec.setup == Setup.EYE_TO_HAND:  # d(R exp(dtheta) P) / d dtheta and d(t + dt) / d dt
                P = self.points(x)[obs.point]
                J_pose = np.concatenate([G_m @ (-R_mount_scene_obs @ skew_matrix(P) @ jacobian_dtheta),
                                         np.broadcast_to(G_m, (M, 2, 3))], axis=2) / spec.pixel_noise_px
            else:
                J_pose = np.concatenate([G_m @ (skew_matrix(p_mount) @ jacobian_dtheta),
                                         G_m @ (-R_mount_scene_obs)], axis=2) / spec.pixel_noise_px
            sigma_t, sigma_r = spec.robot_noise
            prior = np.array([1 / sigma_r] * 3 + [1 / sigma_t] * 3)
        return JacobianBlocks(J_calibration / spec.pixel_noise_px, J_point / spec.pixel_noise_px, J_pose, prior)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """The analytic Jacobian of :meth:`residuals`, dense ``(n_residuals, size)`` (for small problems and
        tests; the solvers work on :meth:`jacobian_blocks`)."""
        blocks = self.jacobian_blocks(x)
        obs = self.obs
        M = len(obs.station)
        J = np.zeros((self.n_residuals, self.size))
        rows = np.arange(2 * M).reshape(M, 2)
        J[: 2 * M, : self.n_calibration] = blocks.calibration.reshape(2 * M, -1)
        point_columns = self.s_points.start + 3 * obs.point[:, None] + np.arange(3)
        J[rows[:, :, None], point_columns[:, None, :]] = blocks.point
        if blocks.pose is not None:
            pose_columns = self.s_poses.start + 6 * obs.station[:, None] + np.arange(6)
            J[rows[:, :, None], pose_columns[:, None, :]] = blocks.pose
            prior_rows = 2 * M + np.arange(6 * self.n_stations)
            J[prior_rows, self.s_poses.start + np.arange(6 * self.n_stations)] = np.tile(blocks.prior,
                                                                                           self.n_stations)
        return J

    def normal_blocks(self, x: np.ndarray, weights: np.ndarray | None = None,
                      residuals: np.ndarray | None = None, jacobian: JacobianBlocks | None = None) -> NormalBlocks:
        """``J^T W J`` and ``J^T W r`` of the whitened residuals by blocks, for residual weights ``W``
        (one per residual, default 1): the camera side (calibration, then pose corrections) dense, each
        point's 3 x 3 block apart. Time and memory grow linearly with the points. ``residuals`` are
        :meth:`residuals` at ``x`` and ``jacobian`` :meth:`jacobian_blocks` when the caller has them already."""
        obs = self.obs
        r = self.residuals(x) if residuals is None else residuals
        blocks = self.jacobian_blocks(x) if jacobian is None else jacobian
        M, S, N = len(obs.station), self.n_stations, self.obs.n_points
        w = np.ones(len(r)) if weights is None else np.asarray(weights, dtype=float)
        w_pixel = w[: 2 * M].reshape(M, 2, 1)
        r_pixel = (w[: 2 * M] * r[: 2 * M]).reshape(M, 2)
        n_cal = self.n_calibration
        has_poses = blocks.pose is not None
        camera = np.concatenate([blocks.calibration, blocks.pose], axis=2) if has_poses else blocks.calibration
        weighted = camera * w_pixel
        n_camera = n_cal + (6 * S if has_poses else 0)
        U = np.zeros((n_camera, n_camera))
        W = np.zeros((N, n_camera, 3))
        g_camera = np.zeros(n_camera)
        flat = camera.reshape(2 * M, -1)
        weighted_flat = weighted.reshape(2 * M, -1)
        U[:n_cal, :n_cal] = weighted_flat[:, :n_cal].T @ flat[:, :n_cal]
        g_camera[:n_cal] = flat[:, :n_cal].T @ r_pixel.ravel()
        by_point = self._by_point
        coupling = np.swapaxes(weighted, 1, 2) @ blocks.point  # (M, n_cal [+ 6], 3)
        W[:, :n_cal] = by_point.sum(coupling[:, :n_cal])
        if has_poses:
            by_station = self._by_station
            per_station = by_station.sum_of_products(weighted, camera)  # (S, n_cal + 6, n_cal + 6)
            gradient = by_station.sum(np.einsum("mri,mr->mi", blocks.pose, r_pixel))  # (S, 6)
            prior_w = w[2 * M:].reshape(S, 6)
            prior_r = r[2 * M:].reshape(S, 6)
            U[:n_cal, n_cal:] = per_station[:, :n_cal, n_cal:].transpose(1, 0, 2).reshape(n_cal, 6 * S)
            U[n_cal:, :n_cal] = per_station[:, n_cal:, :n_cal].reshape(6 * S, n_cal)
            poses = n_cal + 6 * np.arange(S)[:, None] + np.arange(6)  # (S, 6): each station's pose columns
            U[poses[:, :, None], poses[:, None, :]] = per_station[:, n_cal:, n_cal:]
            U[poses, poses] += prior_w * blocks.prior ** 2
            g_camera[n_cal:] = (gradient + prior_w * blocks.prior * prior_r).ravel()
            station_columns = n_cal + 6 * obs.station[:, None] + np.arange(6)
            W[obs.point[:, None], station_columns] = coupling[:, n_cal:]  # each (point, station) pair once
        point_blocks = np.swapaxes(blocks.point * w_pixel, 1, 2) @ blocks.point
        V = by_point.sum(point_blocks)
        g_point = by_point.sum((np.swapaxes(blocks.point, 1, 2) @ r_pixel[:, :, None])[:, :, 0])
        return NormalBlocks(U, W, V, g_camera, g_point, n_cal)


class _Groups:
    """Sums of per-observation arrays by a group index ``(M,)`` in ``0..n-1``; a group without
    observations (a station that sees none of the points) sums to zero."""

    def __init__(self, index: np.ndarray, n: int):
        self.order = slice(None) if np.all(np.diff(index) >= 0) else np.argsort(index, kind="stable")
        ordered = index[self.order]
        self.starts = np.flatnonzero(np.r_[True, np.diff(ordered) != 0]) if ordered.size else np.zeros(0, int)
        self.present = ordered[self.starts]
        self.n = n
        # every group's rows side by side, padded with row M (a zero row :meth:`sum_of_products` appends)
        counts = np.diff(np.r_[self.starts, ordered.size])
        rows = np.arange(ordered.size) if isinstance(self.order, slice) else self.order
        self.padded = np.full((self.starts.size, int(counts.max(initial=0))), ordered.size)
        self.padded[np.repeat(np.arange(self.starts.size), counts),
                    np.arange(ordered.size) - np.repeat(self.starts, counts)] = rows

    def sum(self, values: np.ndarray) -> np.ndarray:
        out = np.zeros((self.n, *values.shape[1:]))
        if self.starts.size:
            out[self.present] = np.add.reduceat(values[self.order], self.starts, axis=0)
        return out

    def sum_of_products(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``sum a_m^T b_m`` by group of ``a (M, R, A)`` and ``b (M, R, B)``, shape ``(n, A, B)``: one batched
        product of the groups' stacked rows, instead of ``M`` small ones and their sum."""
        out = np.zeros((self.n, a.shape[2], b.shape[2]))
        if self.starts.size:
            groups = len(self.padded)
            stacked = [np.concatenate([v, np.zeros((1, *v.shape[1:]))])[self.padded].reshape(groups, -1, v.shape[2])
                       for v in (a, b)]
            out[self.present] = np.swapaxes(stacked[0], 1, 2) @ stacked[1]
        return out
