"""Manipulability-ellipsoid projection (paper eq. 19, Fig. 8)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

import oacfw
from oacfw.metric import Metric, MetricOutput, ScalarSpec
from oacfw.params import PluginParams
from oacfw_plugins.metrics._kinematics import smallest_eigenvectors, trace_kinematics


class ProjectionParams(PluginParams):
    threshold: float = Field(0.9, gt=0.0, lt=1.0,
                             description="projection above which a sample counts as "
                             "'along the least-manipulable axis' [1]")
    degenerate_tol: float = Field(
        1e-9, gt=0.0, description="eigenvalues within this fraction of the largest of the "
        "smallest one span the minimum eigenspace [1]")


def ellipsoid_projection(gram: np.ndarray, direction: np.ndarray,
                         degenerate_tol: float = 1e-9) -> np.ndarray:
    """``|V_hat . v_min|`` of eq. (19) for a batch of points.

    Args:
        gram: ``J_p J_p^T`` of each point's translational Jacobian, shape (n, 3, 3).
        direction: repulsion/restriction directions, shape (n, 3) (any length; normalised
            here; NaN for a zero vector).

    Returns:
        (n,) values in [0, 1].  ``v_min`` is the unit eigenvector of the smallest
        eigenvalue of ``J_p J_p^T`` (closed form, see
        :func:`~oacfw_plugins.metrics._kinematics.smallest_eigenvectors`).  When that
        eigenvalue is repeated (within ``degenerate_tol`` of the largest eigenvalue; e.g. a
        point on the base, J = 0) the minimum axis is not unique and the value is the norm
        of V_hat's projection onto the whole minimum eigenspace, i.e. the largest
        ``|V_hat . v|`` over its unit vectors (1 for J = 0: every direction is least
        manipulable).
    """
    norm = np.linalg.norm(direction, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        v_hat = direction / norm[:, None]
    v_min, hard = smallest_eigenvectors(gram)
    proj = np.abs(np.einsum("ni,ni->n", v_hat, v_min))
    if hard.any():  # close or repeated smallest eigenvalues: full eigendecomposition
        lam, vec = np.linalg.eigh(gram[hard])  # ascending, eigenvectors in columns
        comp = np.einsum("ni,nij->nj", v_hat[hard], vec)  # V_hat in the eigenbasis
        tol = degenerate_tol * np.maximum(lam[:, -1], 0.0) + 1e-300
        in_min = (lam - lam[:, :1]) <= tol[:, None]
        proj[hard] = np.sqrt(np.sum(np.where(in_min, comp**2, 0.0), axis=1))
    proj[~(norm > 0)] = np.nan
    return np.clip(proj, 0.0, 1.0)


class Projection(Metric):
    """How much of the avoidance motion points along the ellipsoid's least axis (eq. 19).

    At every control point where a virtual constraint acts (``cp_active``), the value is
    ``|V_hat . v_min|`` with V_hat the unit direction of the repulsive vector (Flacco) or of
    the equivalent restriction, i.e. the constraint direction ``d`` (Ding, Escobedo; the
    trace's ``cp_dir``), and ``v_min`` the unit eigenvector of the smallest eigenvalue of
    ``J_p J_p^T`` for the point's translational 3x7 Jacobian (see
    :func:`ellipsoid_projection`).  1 = the point is asked to move along its least
    manipulable axis; 0 = orthogonal to it.  The absolute value is taken because an
    eigenvector's sign is arbitrary.

    Scalars are over all active (step, control point) samples: the mean, and the fraction
    above ``threshold`` (0.9).  NaN when no constraint ever acted (e.g. the baseline).

    Series: ``projection`` (T, K), NaN where inactive; ``projection_max`` (T,), the largest
    value over the active points of each step (NaN when none is active), plotted in Fig. 8.
    """

    name = "projection"
    Params = ProjectionParams
    scalars = (
        ScalarSpec("projection_mean", "1", "lower", "mean",
                   "mean |V.v_min| at active control points (eq. 19)"),
        ScalarSpec("projection_above_0_9", "1", "lower", "mean",
                   "fraction of active control-point samples with |V.v_min| > 0.9"),
    )

    def compute(self, run) -> MetricOutput:
        tr = run.trace
        T, K = tr.cp_link.shape
        act = tr.cp_active & (tr.cp_link >= 0)
        proj = np.full((T, K), np.nan)
        if act.any():
            gram = trace_kinematics(run).control_point_gram(tr.cp_link, tr.cp_pos)
            proj[act] = ellipsoid_projection(gram[act], tr.cp_dir[act],
                                             self.params.degenerate_tol)
        valid = np.isfinite(proj)
        samples = proj[valid]
        per_step = np.full(T, np.nan)
        if K:
            per_step = np.where(valid.any(axis=1),
                                np.max(np.where(valid, proj, -1.0), axis=1), np.nan)
        nan = float("nan")
        return MetricOutput(
            {"projection_mean": float(samples.mean()) if samples.size else nan,
             "projection_above_0_9": float(np.mean(samples > self.params.threshold))
             if samples.size else nan},
            {"projection": proj, "projection_max": per_step},
        )


@oacfw.hookimpl
def oacfw_register_metrics(register):
    register(Projection)
