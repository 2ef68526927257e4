"""Inverse dynamics with limits as a least-squares program, solved by quadprog.

Del Prete, *Joint-Space Control* (Optimization-based Robot Control, Univ. of Trento),
eqs. (7)-(15): the computed-torque law is the solution of

    minimise_{a, tau} ||a - a_des||^2   subject to   M a + h = tau                  (7), (9)

and the program takes the limits a closed-form law cannot: torque (10), motor current
i = k_tau tau (11)-(12), joint velocity after one step v + dt a (13)-(14) and the naive
joint position after one step q + dt v + dt^2/2 a (15), which, as the slide warns, asks
for accelerations that torque limits often cannot give: the program is then infeasible.
*MEE5114 Advanced Control for Robotics, Lecture 12: Robot Motion Control* adds the
task: task-space inverse dynamics (TSID, its eq. (8) and the "SID" form after it) and
velocity-resolved differential IK (its eq. (3)).

The package, one file per part:

* :mod:`~tsidedu.qp.limits` -- the limit rows, one function per kind (torque, current,
  velocity, position), as lecture 07 writes them;
* :mod:`~tsidedu.qp.program` -- the rows stacked, C^T = [P M; S], b = c - Z (h, v, q);
* :mod:`~tsidedu.qp.solve` -- :func:`id_qp`, :func:`tsid_qp` and the solvers behind them;
* :mod:`~tsidedu.qp.result` -- :class:`IDQPResult` (active set, cost, KKT residual on demand);
* :mod:`~tsidedu.qp.controllers` -- :class:`IDQPController`, :class:`TSIDController`, built
  once per robot, solved every step, with simulator policies;
* :func:`diff_ik` (velocity-resolved control) lives in :mod:`tsidedu.control.task_space`,
  quadprog's call with its relaxed re-check, and its routine on arrays allocated once (the
  ``Workspace`` every solver calls), in ``tsidedu._quadprog``.

Formulation.  The torque is eliminated, tau = M a + h, so the decision variable is the
acceleration a alone (n unknowns): every bound on tau, i, v+ or q+ is a linear
constraint on a, the Hessian is the identity (ID) or w_task J^T J + w_posture I (TSID),
strictly convex as quadprog's dual active-set method (Goldfarb-Idnani) requires.
Keeping (a, tau) with the equality would double the unknowns and leave a Hessian that
is singular in tau.  quadprog solves

    minimise 1/2 x^T G x - g^T x   subject to   C^T x = b (first meq columns),  C^T x >= b

so ||a - a_des||^2 = 2 (1/2 a^T a - a_des^T a) + const gives G = I, g = a_des.  Each
finite bound is one column of C (a lower bound as is, an upper one negated).  Torque
and current bounds act on the same quantity tau_j = M_j a + h_j (row j of M): per side
the tighter of tau_min and i_min / k_tau (tau_max, i_max / k_tau) is kept.  Velocity
and position bounds are bounds on a_j (divided by dt and dt^2/2), which keeps all
columns of C of comparable size.

Equal bounds.  A lower and an upper bound that are equal (a passive joint, tau_min =
tau_max = 0; i_min = i_max; a locked joint, v_min = v_max; q_min = q_max) pin one
linear function of a.  They become one equality column, among quadprog's first ``meq``,
never two opposite inequalities: a dual active-set method that has added one of those
sees the other violated by rounding and linearly dependent on its active set, and
reports the constraints inconsistent although they are not.

Tolerance.  Bounds can still meet at one state through different limits (a velocity
against a position bound on one joint, several bounds through one vertex, more
equalities than joints that agree); a reported inconsistency is therefore checked once
more with every inequality relaxed by ``RELAX (1 + |b|)`` and every equality widened to
a band of that half-width.  A program infeasible by less than that is solved to that
tolerance; one infeasible by more is ``status="infeasible"`` (or :class:`QPInfeasible`).

The unconstrained optimum (ID).  With G = I the unconstrained minimiser is a_des.  If
a_des meets every limit, it is the solution: ||a - a_des||^2 >= 0 = ||a_des - a_des||^2
for every a, so a_des minimises the cost over all accelerations, hence over the feasible
set that contains it, and strict convexity makes the minimiser unique; the KKT
conditions below hold with every multiplier zero.  The program then returns tau =
M a_des + h (computed torque, eq. (8)); quadprog's routine finds it in its first pass
(``iterations == 1``), in less time than a test of the limits in numpy would take.

KKT residual.  With quadprog's multipliers lambda (one per column of C) the optimality
conditions are: stationarity G x - g - C lambda = 0, primal feasibility (C^T x - b = 0
on the equality columns, >= 0 on the others), dual feasibility lambda >= 0 and
complementarity lambda_i (C^T x - b)_i = 0 on the inequality columns.
``kkt_residual`` is the largest violation of the four (infinity norms), in the units of
the program as posed (N m for torque and current columns, rad/s^2 for velocity and
position columns and for stationarity).
"""
from .._quadprog import RELAX, QPInfeasible
from ..control.task_space import diff_ik
from .controllers import IDQPController, TSIDController
from .limits import BOUNDS
from .result import IDQPResult
from .solve import id_qp, tsid_qp

__all__ = ["BOUNDS", "RELAX", "QPInfeasible", "IDQPResult", "id_qp", "IDQPController", "tsid_qp",
           "TSIDController", "diff_ik"]
