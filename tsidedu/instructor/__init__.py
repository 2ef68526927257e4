"""Instructor-only parts of tsidedu (not in the student edition): the nbgrader course and safe grading.

- :mod:`~tsidedu.instructor.course` -- the course layout, ``release``, ``validate``, ``run_notebook``;
- :mod:`~tsidedu.instructor.grade` -- ``grade``: sanitize, execute, record, feedback, export, checks;
- :mod:`~tsidedu.instructor.execute` -- ``Job``, ``Result``, ``execute_submission``, ``run_jobs``,
  ``RobustExecute``, ``CapOutput``;
- :mod:`~tsidedu.instructor.sandbox` -- ``SandboxedKernelManager`` (bubblewrap, hard limits);
- :mod:`~tsidedu.instructor.integrity` -- digests around each submission, grades cross-checked;
- :mod:`~tsidedu.instructor.submission_files` -- a submission folder is data: links, FIFOs, devices refused;
- :mod:`~tsidedu.instructor.sanitize` -- executed notebooks made inert (nh3) before anyone opens them;
- :mod:`~tsidedu.instructor.feedback` -- feedback pages: exercise titles, hidden tests as outcomes, MathML;
- :mod:`~tsidedu.instructor.lab` -- ``make lab``: the instructor's JupyterLab, not as root;
- :mod:`~tsidedu.instructor.edition` -- the student edition and the package kernels import;
- :mod:`~tsidedu.instructor.samples` -- the generated sample class.
"""
