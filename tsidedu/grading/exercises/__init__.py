"""What the visible tests of the lectures call, one module per lecture (``lNN_name``).

A test cell of ``solutions/NN_name`` keeps only the calls that check; the judges it calls
(a reference built on the package, a closed-loop check of a design, a simulation the answer
is compared with) live in ``tsidedu.grading.exercises.lNN_name`` and ship with the student
edition. Helpers that only the hidden tests use live on the instructor side,
``tsidedu.instructor.hidden.lNN_name``, and never reach the students.
"""
