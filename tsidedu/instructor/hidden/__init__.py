"""What only the hidden tests of the lectures use, one module per lecture (``lNN_name``).

Instructor-only: the student edition leaves ``tsidedu/instructor`` out. Hidden tests run in the
grader's process (:mod:`tsidedu.instructor.verdict`), which has this package; the visible
judges they share with the visible tests are in :mod:`tsidedu.grading.exercises`. Each
lecture's module also holds ``ANSWERS``, its table of
the package calls that compute each exercise's answer (:mod:`tsidedu.instructor.answers`
gathers them; :mod:`tsidedu.instructor.withhold` withholds those calls from the grading kernel).
"""

#: why a lecture keeps its robot model in the grading kernel (a reason of ``ANSWERS["kept"]``)
ROBOT_KEPT = "every simulation, plot and view of the lecture runs the robot model in the kernel"
#: why a lecture keeps a control law its worked examples call at every step (followed by which runs)
IN_THE_LOOP = ("a worked example calls it at every step of a simulation in the kernel: computed by the grader it "
               "took the lecture past its time limit")
