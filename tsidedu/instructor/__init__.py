"""Instructor-only parts of tsidedu (not in the student edition): the nbgrader course and safe grading.

- :mod:`~tsidedu.instructor.course` -- the course layout, ``release``, ``validate``, ``run_notebook``;
- :mod:`~tsidedu.instructor.grade` -- ``grade``: sanitize, execute, record, feedback, export, checks;
- :mod:`~tsidedu.instructor.jobs` -- ``run_jobs``: a grading run's jobs, serially, on local workers or Dask;
- :mod:`~tsidedu.instructor.execute` -- ``Job``, ``Result``, ``execute_submission``;
- :mod:`~tsidedu.instructor.preprocessors` -- every preprocessor of the grading chain (``RobustExecute``,
  ``VerdictExecute``, ``CapOutput``, ``OverwriteKnownCells``) and the one chain the course config sets;
- :mod:`~tsidedu.instructor.runner` -- as root, the job's chain in the unprivileged verdict process;
- :mod:`~tsidedu.instructor.supervisor` / :mod:`~tsidedu.instructor.supervised` -- the root kernel
  supervisor (plain bounded commands) and the verdict process's end of it;
- :mod:`~tsidedu.instructor.verdict` -- test cells judged outside the kernel (the grader's end of
  :mod:`tsidedu.grading.peer`); :mod:`~tsidedu.instructor.worked_examples` -- worked examples served;
- :mod:`~tsidedu.instructor.sandbox` -- ``SandboxedKernelManager`` (bubblewrap, hard limits);
- :mod:`~tsidedu.instructor.withhold` / :mod:`~tsidedu.instructor.answers` -- what a grading kernel lacks,
  per exercise; :mod:`~tsidedu.instructor.review` -- answers flagged for review;
- :mod:`~tsidedu.instructor.integrity` -- digests around each submission, grades cross-checked;
- :mod:`~tsidedu.instructor.record` / :mod:`~tsidedu.instructor.incremental` -- one gradebook session,
  the digests that make a regrade incremental;
- :mod:`~tsidedu.instructor.submission_files` -- a submission folder is data: links, FIFOs, devices refused;
- :mod:`~tsidedu.instructor.sanitize` -- executed notebooks made inert (nh3) before anyone opens them;
- :mod:`~tsidedu.instructor.feedback` -- feedback pages: exercise titles, hidden tests as outcomes, MathML;
- :mod:`~tsidedu.instructor.similarity`, :mod:`~tsidedu.instructor.item_report`,
  :mod:`~tsidedu.instructor.lms`, :mod:`~tsidedu.instructor.draws` -- after grading;
- :mod:`~tsidedu.instructor.lab` -- ``make lab``: the instructor's JupyterLab, not as root;
- :mod:`~tsidedu.instructor.edition` -- the student edition and the package kernels import;
- :mod:`~tsidedu.instructor.samples` -- the generated sample class.
"""
import sys

#: jsonschema checks the "iri" format with ``rfc3987_syntax`` where it is installed, which compiles a
#: grammar on import: about 1.4 s of CPU, 40 % of the start-up of every process that grades (the grading
#: process, each Dask worker, each job's verdict process). The notebook schema nbformat validates against
#: has no IRI format, so the instructor's processes do without it (jsonschema then leaves that format
#: unchecked); where it was imported already, it stays.
sys.modules.setdefault("rfc3987_syntax", None)
