"""Helpers that the nbgrader test cells of the lectures call.

A test cell compares the student's answer with the reference package, on the visible
inputs first and then, after ``### BEGIN HIDDEN TESTS``, on fresh random inputs, and fails
with an :class:`AssertionError` whose first line says, in physical terms, what is wrong
and where (an exercise still a stub: a :class:`NotImplementedError` that names it, the same
whether a check or the cell calls it)::

    from tsidedu import motor as reference
    from tsidedu.grading import check_function, random_inputs, random_state

    check_function(motor_J, reference.J_formula,
                   inputs=[(2e-4, 0.5, 50)], names=("Jm", "Jl", "n"), units="kg·m²")
    ### BEGIN HIDDEN TESTS
    check_function(motor_J, reference.J_formula,
                   inputs=random_inputs(random_state(), 5, Jm=(1e-5, 1e-3), Jl=(0.1, 2.0), n=(5, 200)),
                   units="kg·m²")
    ### END HIDDEN TESTS

The API, by concern:

- inputs (:mod:`.inputs`): :func:`random_state` (visible tests fix the seed, hidden tests
  draw fresh), :func:`random_inputs` (argument sets drawn from ranges), :func:`random_spd`;
- comparisons (:mod:`.checks`, messages in :mod:`.messages`): :func:`check_function`
  (student function vs reference function on argument sets, ``substitute=`` to grade
  without the cascade of a wrong earlier helper), :func:`check_value`,
  :func:`check_threshold` (stable just below, unstable just above),
  :func:`check_constraint_rows` (rows ``C^T x >= b`` accept exactly the feasible set);
- behaviour (:mod:`.behaviour`): :func:`check_tracking`, :func:`check_limits` on a
  simulation log.

Where the verdict is made. In the lab (the student's Validate) a test cell runs in the
student's kernel. While grading, :class:`tsidedu.instructor.preprocessors.VerdictExecute` runs
it in the grader's process, the student's names being proxies that call into the kernel
through :mod:`.channel` (plain data only); the same functions, the same messages. The
package inside the grading kernel lacks the reference implementations of the lecture
being graded (:mod:`tsidedu.instructor.withhold`).

Two nbgrader rules for test cells (nbgrader.utils.determine_grade): a test cell that
writes to stderr scores 0, and one whose last line evaluates to a number is given that
number as partial credit. The checks return None and silence Python warnings raised
while the functions under test run, so a correct answer that warns keeps its points.
"""
from tsidedu.grading.behaviour import check_limits, check_tracking
from tsidedu.grading.checks import check_constraint_rows, check_function, check_threshold, check_value
from tsidedu.grading.display import show_checks_briefly
from tsidedu.grading.inputs import random_inputs, random_spd, random_state

__all__ = ["random_state", "random_inputs", "random_spd", "check_function", "check_value",
           "check_threshold", "check_constraint_rows", "check_tracking", "check_limits"]

show_checks_briefly()  # inside IPython a failed check shows its message, not a traceback (.display)
