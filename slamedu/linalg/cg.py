r"""Conjugate gradients preconditioned with an earlier factorisation: the step of a Newton-type iteration
between factorisations (the Gauss-Newton smoother's ``reuse_factorisation``, the mean field's long runs).

Each iteration is one product with the matrix and one solve with the preconditioner; with an earlier
iteration's factor :math:`\tilde H` of a matrix :math:`H` that changed little, :math:`\tilde H^{-1} H \approx I`
and a few iterations reach the tolerance.
"""
from __future__ import annotations

#: Conjugate gradients preconditioned with the last factorisation stop when the residual's
#: preconditioned norm is this fraction of the right-hand side's (the step's energy-norm error)...
CG_TOLERANCE = 1e-3
#: ... within this many iterations (the Gauss-Newton smoother's ``Settings.max_cg_iterations``); otherwise H is factorised afresh.
MAX_CG_ITERATIONS = 8


def preconditioned_cg(matvec, rhs, precondition, tolerance, max_iterations):
    """``(x, iterations, ok)``: conjugate gradients for ``H x = rhs`` preconditioned by ``precondition``
    (:math:`\\approx H^{-1}`), started from ``precondition(rhs)``; ``ok`` when the residual's
    preconditioned norm fell to ``tolerance`` times the right-hand side's."""
    x = precondition(rhs)
    target = tolerance ** 2 * max(float(rhs @ x), 0.0)
    r = rhs - matvec(x)
    z = precondition(r)
    rz = float(r @ z)
    if rz <= target:
        return x, 0, True
    p = z
    for iteration in range(1, max_iterations + 1):
        q = matvec(p)
        curvature = float(p @ q)
        if not curvature > 0:
            return x, iteration, False
        alpha = rz / curvature
        x += alpha * p
        r -= alpha * q
        z = precondition(r)
        rz_next = float(r @ z)
        if rz_next <= target:
            return x, iteration, True
        p = z + (rz_next / rz) * p
        rz = rz_next
    return x, max_iterations, False
