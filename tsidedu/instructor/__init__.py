"""Instructor-only parts of tsidedu (not in the student edition): the nbgrader course and safe grading.

- :mod:`~tsidedu.instructor.course` -- the course layout, ``release``, ``validate``, ``run_notebook``;
- :mod:`~tsidedu.instructor.grade` -- ``grade``: sanitize, execute, record, feedback, export, checks;
- :mod:`~tsidedu.instructor.execute` -- ``Job``, ``Result``, ``execute_submission``, ``run_jobs``,
  ``RobustExecute``, ``CapOutput``;
- :mod:`~tsidedu.instructor.sandbox` -- ``SandboxedKernelManager`` (bubblewrap, hard limits);
- :mod:`~tsidedu.instructor.integrity` -- digests around each submission, grades cross-checked;
- :mod:`~tsidedu.instructor.edition` -- the student edition and the package kernels import;
- :mod:`~tsidedu.instructor.samples` -- the generated sample class.
"""
