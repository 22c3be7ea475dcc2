"""Variance components of a refined fit with robot noise (Förstner): the image coordinates, the flange
rotations and the flange positions are three observation groups, each with its own standard deviation.

A group's variance factor is its weighted squared residuals over its redundancy. The redundancy of a pose
prior row is ``1 - w [N^-1]_ii`` (``w`` its weight, ``N`` the normal matrix); the image coordinates get the
rest of the total redundancy. :class:`GroupSystem` keeps the normal equations split by group at one
linearisation point, so that the groups can be reweighted — and the weighted least-squares problem
re-solved, linearised — without new Jacobians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal.solvers.engine.model import JacobianBlocks, NormalBlocks, ReprojectionModel
from selfcal.solvers.engine.normal_equations import BlockNormal, block_normal

#: The observation groups, in the order of a factors tuple.
GROUPS = ("pixel", "rotation", "position")
#: The smallest standard deviation of a group relative to its stated or start value: exact data would drive it
#: to 0, and weights that far apart beyond what the arithmetic resolves.
FLOOR = 0.01


@dataclass(frozen=True)
class GroupSystem:
    """The normal equations of a robot-noise fit at ``x``, split into the image rows and the pose priors.

    Attributes
    ----------
    model : ReprojectionModel
        Its spec's sigmas are the unit of every factor.
    pixel : NormalBlocks
        ``J^T W J`` and ``J^T W r`` of the image rows alone (whitened with the spec's pixel noise).
    jacobian : JacobianBlocks
    pixel_residuals : numpy.ndarray, shape (M, 2)
        Whitened image residuals at ``x``.
    corrections : numpy.ndarray, shape (S, 6)
        The pose corrections at ``x`` (rotation vector, then translation).
    prior : numpy.ndarray, shape (S, 6)
        The pose priors' whitening (``1 / sigma``), times the square root of a robust loss's weights.
    pixel_weights : numpy.ndarray, shape (M, 2)
        A robust loss's weights of the image rows (1 without one).
    """

    model: ReprojectionModel
    pixel: NormalBlocks
    jacobian: JacobianBlocks
    pixel_residuals: np.ndarray
    corrections: np.ndarray
    prior: np.ndarray
    pixel_weights: np.ndarray

    @classmethod
    def at(cls, model: ReprojectionModel, x: np.ndarray, weights: np.ndarray | None = None) -> GroupSystem:
        """Split the normal equations of ``model`` at ``x`` (residual ``weights`` of a robust loss)."""
        r = model.residuals(x)
        n_pixel, S = 2 * model.obs.station.size, model.n_stations
        w = np.ones(len(r)) if weights is None else np.asarray(weights, dtype=float)
        pixel_only = np.concatenate([w[:n_pixel], np.zeros(6 * S)])
        sigma_t, sigma_r = model.spec.robot_noise
        jacobian = model.jacobian_blocks(x)
        whitening = np.array([1 / sigma_r] * 3 + [1 / sigma_t] * 3)
        return cls(model, model.normal_blocks(x, pixel_only, r, jacobian), jacobian,
                   r[:n_pixel].reshape(-1, 2), model.pose_corrections(x),
                   whitening * np.sqrt(w[n_pixel:].reshape(S, 6)), w[:n_pixel].reshape(-1, 2))

    def normal(self, factors: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> BlockNormal:
        """The normal equations with each group's variance multiplied by its factor (``GROUPS`` order)."""
        pixel, rotation, position = factors
        blocks, model = self.pixel, self.model
        prior_weight = (self.prior ** 2 / np.array([rotation] * 3 + [position] * 3))  # (S, 6)
        poses = model.n_calibration + np.arange(6 * model.n_stations)
        U = blocks.U / pixel
        U[poses, poses] += prior_weight.ravel()
        g_camera = blocks.g_camera / pixel
        g_camera[poses] += (prior_weight * self.corrections).ravel()
        return block_normal(model, NormalBlocks(U, blocks.W / pixel, blocks.V / pixel, g_camera,
                                                blocks.g_point / pixel, blocks.n_calibration))

    def components(self, factors: tuple[float, float, float], normal: BlockNormal,
                   step: np.ndarray | None = None) -> dict[str, tuple[float, float]]:
        """Each group's squared residuals (in units of its factor) and redundancy, at ``x`` or, linearised,
        at ``x + step`` (``step`` in the parameters' own units)."""
        model = self.model
        residuals, corrections = self.pixel_residuals, self.corrections
        if step is not None:
            obs, J = model.obs, self.jacobian
            poses = step[model.s_poses].reshape(-1, 6)
            residuals = (residuals + J.calibration @ step[:model.n_calibration]
                         + np.einsum("mij,mj->mi", J.point, step[model.s_points].reshape(-1, 3)[obs.point])
                         + np.einsum("mij,mj->mi", J.pose, poses[obs.station]))
            corrections = corrections + poses
        pixel, rotation, position = factors
        prior_squares = (corrections * self.prior) ** 2
        S = model.n_stations
        hat = (normal.camera_variances()[model.n_calibration:].reshape(S, 6) * self.prior ** 2
               / np.array([rotation] * 3 + [position] * 3))
        r_rotation, r_position = 3 * S - hat[:, :3].sum(), 3 * S - hat[:, 3:].sum()
        total = 2 * model.obs.station.size + 6 * S - model.size
        return {"pixel": (float(np.sum(self.pixel_weights * residuals ** 2) / pixel),
                          float(total - r_rotation - r_position)),
                "rotation": (float(prior_squares[:, :3].sum() / rotation), float(r_rotation)),
                "position": (float(prior_squares[:, 3:].sum() / position), float(r_position))}


def pixel_share(system: GroupSystem) -> tuple[BlockNormal, dict[str, tuple[float, float]], float]:
    """The normal equations with the image noise rescaled to what the residuals say and the robot noise kept
    as stated: the covariance then scales only the share of the variance that the residuals estimate.

    Returns
    -------
    normal : BlockNormal
    components : dict
        The variance components at the stated noise.
    factor : float
        The image group's variance factor.
    """
    components = system.components((1.0, 1.0, 1.0), system.normal())
    squares, redundancy = components["pixel"]
    factor = max(squares / redundancy, FLOOR ** 2) if redundancy > 0 else 1.0  # NaN (undetermined): 1
    return system.normal((factor, 1.0, 1.0)), components, factor


def linearised_factors(system: GroupSystem, fixed: set[str], floors: tuple[float, float, float], *,
                       min_redundancy: float, iterations: int = 100,
                       tolerance: float = 1e-2) -> tuple[tuple[float, float, float], set[str], np.ndarray]:
    """Förstner's iteration at one linearisation point: re-solve the linearised problem with the current
    factors, re-estimate each free group's factor from its share of the residual and of the redundancy,
    until every share is within ``tolerance`` of 1.

    Parameters
    ----------
    system : GroupSystem
    fixed : set of str
        Groups whose factor stays 1.
    floors : tuple of float
        The smallest factor of each group. Exact poses drive the robot's factors there (a strong prior has
        no redundancy left), which is the right answer for them.
    min_redundancy : float
        When the image group's redundancy falls below this the pose corrections absorb the image residuals
        (for example two points per station): the image noise cannot be told from the robot's, it joins
        ``fixed`` (its factor back to 1) and the iteration starts again.

    Returns
    -------
    factors : tuple of float
        Each group's variance factor, ``GROUPS`` order.
    fixed : set of str
    step : numpy.ndarray
        The linearised solution's step from the linearisation point at the last factors (parameter units):
        where to start the nonlinear problem at them.
    """
    fixed = set(fixed)
    factors = previous = np.ones(3)
    step = np.zeros(system.model.size)
    for _ in range(iterations):
        normal = system.normal(tuple(factors))
        try:
            new_step = normal.solve(0.0) / normal.scale
        except np.linalg.LinAlgError:  # weights too far apart for the arithmetic: keep the last factors
            factors = previous
            break
        components = system.components(tuple(factors), normal, new_step)
        if not all(np.isfinite(components[g][1]) for g in GROUPS):  # a singular system: keep the last factors
            factors = previous
            break
        step = new_step
        if "pixel" not in fixed and components["pixel"][1] < min_redundancy:
            fixed.add("pixel")
            factors = previous = np.ones(3)
            continue
        shares = np.array([1.0 if g in fixed else components[g][0] / components[g][1] for g in GROUPS])
        previous, factors = factors, np.maximum(factors * shares, floors)
        if np.all(np.abs(shares - 1) < tolerance):
            break
    return tuple(float(f) for f in factors), fixed, step
