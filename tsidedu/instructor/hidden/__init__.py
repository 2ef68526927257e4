"""What only the hidden tests of the lectures use, one module per lecture (``lNN_name``).

Instructor-only: the student edition leaves ``tsidedu/instructor`` out. Hidden tests run in the
grader's process (:mod:`tsidedu.instructor.verdict`), which has this package; the visible
judges they share with the visible tests are in :mod:`tsidedu.grading.exercises`.
"""
