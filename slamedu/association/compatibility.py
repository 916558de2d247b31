r"""Individual and joint compatibility: is measurement :math:`z_i` the landmark :math:`m_j`?

One step's question is asked of a Gaussian belief :math:`N(\mu, P)` over the pose :math:`s` and
:math:`n` candidate landmarks :math:`m_1, \dots, m_n` (the EKF's joint state, a smoother's marginals,
a particle's own map). The pairing :math:`a = (i, j)`, measurement :math:`i` of landmark :math:`j`,
predicts :math:`\hat z_a = h(\mu_s, \mu_j)`; linearised, its innovation and covariance are

.. math::

    y_a = z_i \ominus h(\mu_s, \mu_j), \qquad
    H_a = [\,H_{s,a}\ \ 0 \cdots H_{m,a} \cdots 0\,], \qquad
    S_a = H_a P H_a^\top + R,

and the **individual compatibility** test accepts the pairing when its squared Mahalanobis
distance lies inside the :math:`\chi^2_2` gate,

.. math:: D_a^2 = y_a^\top S_a^{-1} y_a < \chi^2_{2}(\alpha).

A **hypothesis** :math:`\mathcal H = (a_1, \dots, a_p)` pairs p measurements (each landmark at most
once). Its pairings share the pose (and the landmarks' correlations), so their innovations are
correlated: stacked, :math:`y_{\mathcal H}` has covariance
:math:`S_{\mathcal H} = H_{\mathcal H} P H_{\mathcal H}^\top + I_p \otimes R`, and the hypothesis is
**jointly compatible** when

.. math:: D_{\mathcal H}^2 = y_{\mathcal H}^\top S_{\mathcal H}^{-1} y_{\mathcal H} < \chi^2_{2p}(\alpha).

Pairings that are each plausible can be jointly impossible (two measurements that each fit some
landmark, but would need the pose to move two ways at once): that is what joint compatibility
sees and individual compatibility does not (Neira and Tardós 2001).

:class:`StepProblem` holds one step's linearisation; :meth:`StepProblem.individual` gives every
:math:`D^2_{ij}`, :meth:`StepProblem.joint` the blocks of :math:`S_{\mathcal H}` for any set of
pairings, and :func:`joint_nis` the :math:`D^2_{\mathcal H}` of one hypothesis.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import special

from ..validation import finite_array, positive_scalar


@lru_cache(maxsize=256)
def chi2_threshold(probability: float, dof: int) -> float:
    r"""The gate :math:`\chi^2_{\text{dof}}(\alpha)`: the quantile of probability ``probability``, that is
    :math:`2\,P^{-1}(\text{dof}/2, \alpha)` with :math:`P` the regularised lower incomplete gamma function
    (scipy.stats' ``chi2.ppf`` to the last bit, without importing scipy.stats: its import alone holds
    40-80 MB resident, which a ``compare`` run need not)."""
    return float(2.0 * special.gammaincinv(0.5 * dof, probability))


def gate_probability(name: str, value) -> float:
    """A gate's probability in (0, 1), e.g. 0.99, checked."""
    value = positive_scalar(name, value)
    if not value < 1:
        raise ValueError(f"{name}: expected a probability in (0, 1), e.g. 0.99, got {value!r}")
    return value


@dataclass(frozen=True, eq=False)
class StepProblem:
    r"""One step's association problem, linearised at the belief's mean.

    ``y`` (k, n, 2): the innovation :math:`z_i \ominus h(\mu_s, \mu_j)` of every pairing;
    ``h_pose`` (k, n, 2, 3) and ``h_landmark`` (k, n, 2, 2): its Jacobians;
    ``cov`` (3 + 2n, 3 + 2n): the covariance of (pose, candidate 1, ..., candidate n);
    ``obs_noise`` (2, 2): R. Pairings that cannot be (the landmark out of reach) may carry
    ``np.inf`` in ``y``: their distance is infinite.
    """

    y: np.ndarray
    h_pose: np.ndarray
    h_landmark: np.ndarray
    cov: np.ndarray
    obs_noise: np.ndarray

    @property
    def n_measurements(self) -> int:
        return self.y.shape[0]

    @property
    def n_landmarks(self) -> int:
        return self.y.shape[1]

    @classmethod
    def linearise(cls, sensor, pose, landmarks, cov, z, obs_noise) -> "StepProblem":
        r"""The problem of measurements ``z`` (k, 2) against ``landmarks`` (n, 2) seen from ``pose`` (3,),
        with the joint covariance ``cov`` (3 + 2n, 3 + 2n) of pose and landmarks (block-diagonal for
        a belief that holds only marginals) and the sensor's noise ``obs_noise``."""
        z = finite_array("z", z, (None, 2))
        landmarks = finite_array("landmarks", landmarks, (None, 2))
        n = len(landmarks)
        cov = finite_array("cov", cov, (3 + 2 * n, 3 + 2 * n))
        predicted = sensor.h(pose, landmarks)  # (n, 2)
        y = sensor.residual(z[:, None, :], predicted[None, :, :])  # (k, n, 2)
        h_pose, h_landmark = sensor.jacobians(pose, landmarks)
        k = len(z)
        return cls(y=y, h_pose=np.broadcast_to(h_pose, (k, n, 2, 3)), h_landmark=np.broadcast_to(h_landmark, (k, n, 2, 2)),
                   cov=cov, obs_noise=np.asarray(obs_noise, float))

    def subset(self, landmarks) -> "StepProblem":
        """The same problem with only the candidate ``landmarks`` (indices into this problem's), in that order."""
        landmarks = np.asarray(landmarks, dtype=int)
        keep = np.concatenate([np.arange(3), (3 + 2 * landmarks[:, None] + np.arange(2)).ravel()])
        return StepProblem(y=self.y[:, landmarks], h_pose=self.h_pose[:, landmarks],
                           h_landmark=self.h_landmark[:, landmarks], cov=self.cov[np.ix_(keep, keep)],
                           obs_noise=self.obs_noise)

    def innovation_covs(self) -> np.ndarray:
        r"""(k, n, 2, 2): :math:`S_{ij} = H_s P_{ss} H_s^\top + H_s P_{sj} H_m^\top + H_m P_{js} H_s^\top
        + H_m P_{jj} H_m^\top + R`, every pairing at once."""
        n = self.n_landmarks
        cov = self.cov
        pose_cov = cov[:3, :3]
        cross = cov[:3, 3:].reshape(3, n, 2).transpose(1, 0, 2)  # (n, 3, 2): P_{s, j}
        idx = np.arange(n)
        landmark_cov = cov[3:, 3:].reshape(n, 2, n, 2)[idx, :, idx, :]  # (n, 2, 2): P_{jj}
        hs, hm = self.h_pose, self.h_landmark
        mixed = np.einsum("knab,nbc,kndc->knad", hs, cross, hm)
        s = (np.einsum("knab,bc,kndc->knad", hs, pose_cov, hs) + mixed + np.swapaxes(mixed, -1, -2)
             + np.einsum("knab,nbc,kndc->knad", hm, landmark_cov, hm) + self.obs_noise)
        return 0.5 * (s + np.swapaxes(s, -1, -2))

    def individual(self) -> np.ndarray:
        r"""(k, n): the squared Mahalanobis distance :math:`D^2_{ij} = y^\top S^{-1} y` of every pairing
        (inf where the innovation is not finite)."""
        s = self.innovation_covs()
        y = self.y
        finite = np.all(np.isfinite(y), axis=-1)
        safe = np.where(finite[..., None], y, 0.0)
        # the 2x2 inverse written out: one pass over k*n pairings
        det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
        d2 = (s[..., 1, 1] * safe[..., 0] ** 2 - 2 * s[..., 0, 1] * safe[..., 0] * safe[..., 1]
              + s[..., 0, 0] * safe[..., 1] ** 2) / det
        return np.where(finite, d2, np.inf)

    def joint(self, pairs) -> tuple[np.ndarray, np.ndarray]:
        r"""``(y (p, 2), S (2p, 2p))`` of the pairings ``pairs`` ((p, 2) rows ``(i, j)``): the stacked
        innovation and its covariance :math:`H P H^\top + R` on the diagonal blocks of pairings of one
        measurement (pairings of distinct measurements have independent noise).

        :math:`G_a = H_a P` (2 x (3+2n)) is formed for each pairing, so that the cross block of
        two pairings is :math:`G_a H_b^\top`, only the pose and landmark columns of b.
        """
        pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
        i, j = pairs[:, 0], pairs[:, 1]
        p = len(pairs)
        hs, hm = self.h_pose[i, j], self.h_landmark[i, j]  # (p, 2, 3), (p, 2, 2)
        cols = 3 + 2 * j[:, None] + np.arange(2)  # (p, 2)
        cov = self.cov
        g = hs @ cov[:3] + np.einsum("pab,pbn->pan", hm, cov[cols])  # (p, 2, 3+2n)
        s = np.einsum("pan,qbn->paqb", g[:, :, :3], hs) if p else np.zeros((0, 2, 0, 2))
        s = s + np.einsum("paqc,qbc->paqb", g[:, :, cols], hm) if p else s
        same = i[:, None] == i[None, :]
        s = s + same[:, None, :, None] * self.obs_noise[None, :, None, :]
        s = s.reshape(2 * p, 2 * p)
        return self.y[i, j], 0.5 * (s + s.T)


def joint_nis(problem: StepProblem, pairs) -> float:
    r""":math:`D^2_{\mathcal H} = y_{\mathcal H}^\top S_{\mathcal H}^{-1} y_{\mathcal H}` of the hypothesis
    ``pairs`` ((p, 2) rows ``(measurement, landmark)``); 0 for the empty hypothesis."""
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    if len(pairs) == 0:
        return 0.0
    y, s = problem.joint(pairs)
    y = y.reshape(-1)
    return float(y @ np.linalg.solve(s, y))
