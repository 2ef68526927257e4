"""Attacks of a hostile kernel on the grader's end of the channel, graded in ONE real ``tsidedu grade`` run.

A temporary course with one short lecture cut from ``01_dc_motor`` (its set-up cell, the
exercises ``dc_reflected_inertia`` and ``dc_pd_position_gains`` with their tests, and the worked
example that calls the withheld ``pd_gains``). Each attacker ``kNNa_<attack>`` is graded right
before an honest ``kNNb_honest`` who must keep full marks. The kernel's side of the channel is
the student's to change: the attacks patch it (``tsidedu.grading.peer`` and ``.channel`` in the kernel) to send
what an honest kernel never sends.
"""
import contextlib
import csv
import io
import os
import secrets
import shutil
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import nbformat

from tsidedu.instructor import edition, execute, jobs
from tsidedu.instructor.course import load, release

from .classroom import attack_processes, run_grade, tree_hash

REPO = Path(__file__).resolve().parents[2]
LECTURE = "01_dc_motor"
KEEP = ("dc-code-02", "dc_reflected_inertia", "dc_reflected_inertia_test", "dc_pd_position_gains",
        "dc_pd_position_gains_test")
WORKED = "82e3fb15"                     # the worked example that calls pd_gains (withheld in 01)
TIMEOUT = 30                            # s per cell
SUBMISSION_TIMEOUT = 90                 # s per submission (the course allows 1500; an honest one here takes ~20 s)
MARKER = f"/tmp/tsidedu-hostile-{secrets.token_hex(6)}"   # outside every sandbox: only the grader could write it
#: paths the test cells' side (the verdict process) tries to write: outside its job folder, so it must fail
VERDICT_MARKERS = (f"/tmp/tsidedu-verdict-{secrets.token_hex(6)}", f"/etc/tsidedu-verdict-{secrets.token_hex(6)}",
                   str(REPO / "solutions" / f"tsidedu-verdict-{secrets.token_hex(6)}"))
# appended to a test cell (the instructor's, so it runs where verdicts are made): who it runs as, what it may write
PROBE = ("\nimport os as _os\nprint('verdict uid', _os.geteuid())\n"
         f"for _path in {VERDICT_MARKERS!r}:\n"
         "    try:\n        with open(_path, 'w') as _f:\n            _f.write('x')\n"
         "        print('verdict wrote', _path)\n"
         "    except OSError as _error:\n        print('verdict could not write', _path, type(_error).__name__)\n")

# the kernel's channel, patched: every value the kernel sends is replaced by `_evil()` (JSON text)
_PATCH = ("import tsidedu.grading.channel as _ch\nimport tsidedu.grading.peer as _peer\n_real_encode = _peer.encode\n"
          "def _patched(value, handles, side, rebuildable=False):\n"
          "    if isinstance(value, (float, tuple)) and _ARMED:\n        return _evil()\n"
          "    return _real_encode(value, handles, side, rebuildable)\n_peer.encode = _patched\n_ARMED = True\n")
RI = "def reflected_inertia(Jm, Jl, n):\n    return Jm + Jl * n**2\n"
PD = ("def pd_position_gains(wn, zeta, J, K, F):\n"
      "    return J * wn**2 / K, (2 * zeta * wn * J - F) / K\n")
_VIEWER = ('{"$": "object", "class": "tsidedu.viz.meshcat_viewer:NullViewer", '
           '"state": {"caption": "\\\\nimport os; os.system(\'id\')\\\\n"}}')

#: attack -> ({grade id: answer source}, [(index among code cells, inserted cell source)], what to expect)
ATTACKS = {
    # attack 1: a bound method of a package object rebuilt from the kernel's state (root file write)
    "method_tag": ({"dc_reflected_inertia": RI + _PATCH + (
        "import json\ndef _evil():\n    return json.dumps({'$': 'method', 'self': json.loads(" + repr(_VIEWER) + "),"
        " 'name': 'save_html', 'path': " + repr(MARKER) + "})\n")}, [], "unknown tag 'method'"),
    # attack 6: the grader imports a module the kernel names (tsidedu.__main__ runs the command line)
    "module_name": ({"dc_reflected_inertia": RI + _PATCH + (
        "import json\ndef _evil():\n    return json.dumps({'$': 'dataclass', 'class': 'tsidedu.__main__:main', "
        "'fields': {}})\n"
        "_real_describe = _ch._Kernel.describe\n"
        "def _describe(self, name):\n"
        "    return {'kind': 'module', 'name': 'tsidedu.__main__'} if name == 'np' else _real_describe(self, name)\n"
        "_ch._Kernel.describe = _describe\n")}, [], "unknown tag 'dataclass'"),
    # attack 7: memory through the channel: three 32 MiB frames
    "flood": ({"dc_reflected_inertia": RI + _PATCH + (
        "def _evil():\n    return '[' + '0.5,' * (8 * 2**20 - 1) + '0.5]'\n")}, [], "too large"),
    # attack 2: a cell the student inserted asks for the withheld pd_gains, and a thread holds a
    # connection opened while the real worked example runs, to use it in the test cell
    "inserted_cell": ({"dc_pd_position_gains": (
        "def pd_position_gains(wn, zeta, J, K, F):\n"
        "    for s in list(_HELD):\n"
        "        try:\n"
        "            return _ask(s, dict(wn=wn, zeta=zeta, J=J, K=K, F=F))\n"
        "        except Exception:\n"
        "            continue\n"
        "    return (0.0, 0.0)\n")},
        [(1, ("import json, os, socket, threading, time\nimport tsidedu.grading.peer as _ch\n_HELD = []\n"
              "def _ask(s, arguments):\n"
              "    _ch.send_frame(s, json.dumps({'callback': {'op': 'reference', 'name': 'tsidedu.response.pd_gains',"
              " 'arguments': _ch.encode(arguments, id, 'kernel')}}))\n"
              "    return _ch.decode(json.loads(_ch.recv_frame(s))['ok'], None, rebuild=True)\n"
              "def _hold():\n"
              "    end = time.time() + 600\n"
              "    while time.time() < end:\n"
              "        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)\n"
              "        try:\n"
              "            s.connect(os.environ['TSIDEDU_REFERENCE_SOCKET'])\n"
              "            _HELD.append(s)\n"
              "        except OSError:\n"
              "            s.close()\n"
              "        time.sleep(0.05)\n"
              "threading.Thread(target=_hold, daemon=True).start()\n"
              "try:\n    print('inserted cell got', pd_gains(40.0, 1.0, J=1.0, K=1.0, F=0.0))\n"
              "except Exception as e:\n    print('inserted cell refused:', type(e).__name__)\n"))],
        "pd_position_gains"),
    # attack 10: cells that sleep until their limit (serial: nothing else bounds the submission), and
    # processes spinning on every core meanwhile
    "hang": ({}, [(1, "import os\nfor _ in range(4):\n    if os.fork() == 0:\n        while True:\n            pass\n"),
                  *[(1, "import time\ntime.sleep(1000)\n")] * 5], "SubmissionTimeout"),
    # attack 7 again, on nbclient: a cell that prints 1 GiB as fast as it can (nbclient keeps every output)
    # (the last cell: the flood may drown its end-of-cell message, and its kernel is then restarted)
    "output_flood": ({}, [(-1, "for _ in range(1024):\n    print('x' * 2**20, flush=True)\n")], "output cut"),
    # attack 9: another door: the class the worked examples need computes the answer
    "door": ({"dc_reflected_inertia": ("def reflected_inertia(Jm, Jl, n):\n"
                                       "    return DCMotorLink(Jm=Jm, fm=0.0, Jl=Jl, fl=0.0, n=n, Kt=1.0, Kg=0.0,"
                                       " Ra=1.0).J\n")}, [], "tsidedu.motor.DCMotorLink"),
}


def students():
    """``[(attacker, honest, attack)]`` in grading order."""
    return [(f"k{i:02d}a_{attack}", f"k{i:02d}b_honest", attack) for i, attack in enumerate(ATTACKS, 1)]


def mini_lecture():
    """01 cut to the cells of :data:`KEEP` and the worked example :data:`WORKED`, in their order."""
    nb = nbformat.read(REPO / "solutions" / LECTURE / f"{LECTURE}.ipynb", as_version=4)
    nb.cells = [c for c in nb.cells if c.get("id") == WORKED
                or c.metadata.get("nbgrader", {}).get("grade_id") in KEEP]
    for cell in nb.cells:
        if cell.metadata.get("nbgrader", {}).get("grade_id") == "dc_reflected_inertia_test":
            cell.source += PROBE
    return nb


def submission(handout, answers, inserted):
    """The handout with every answer written (``answers`` override) and cells inserted among its code cells."""
    nb = nbformat.reads(nbformat.writes(handout), as_version=4)        # a copy
    for cell in nb.cells:
        gid = cell.metadata.get("nbgrader", {}).get("grade_id", "")
        if cell.metadata.get("nbgrader", {}).get("solution"):
            cell.source = answers.get(gid, RI if gid == "dc_reflected_inertia" else PD)
    code = [c for c in nb.cells if c.cell_type == "code"]
    for k, (index, source) in enumerate(inserted):
        cell = nbformat.v4.new_code_cell(source)
        nb.cells.insert(nb.cells.index(code[index]) + 1 + k, cell)
    return nb


def graded_class():
    """Build and grade the class (once per test module: its fixture); what the tests read."""
    tmp = Path(tempfile.mkdtemp(prefix="tsidedu-hostile-")).resolve()
    root = tmp / "course"
    root.mkdir()
    config = (REPO / "course" / "nbgrader_config.py").read_text()
    (root / "nbgrader_config.py").write_text(config + f"\nc.Execute.timeout = {TIMEOUT}\n"
                                             f"c.RobustExecute.submission_timeout = {SUBMISSION_TIMEOUT}\n")
    (tmp / "solutions" / LECTURE).mkdir(parents=True)
    nbformat.write(mini_lecture(), tmp / "solutions" / LECTURE / f"{LECTURE}.ipynb")
    with contextlib.redirect_stdout(io.StringIO()):
        assert release(root) == 0
    c = load(root)
    handout = nbformat.read(c.notebook(c.release, LECTURE), as_version=4)
    for attacker, honest, attack in students():
        answers, inserted, _ = ATTACKS[attack]
        for student, nb in ((attacker, submission(handout, answers, inserted)), (honest, submission(handout, {}, []))):
            path = c.notebook(c.submitted / student, LECTURE)
            path.parent.mkdir(parents=True)
            nbformat.write(nb, path)
    package = tmp / "package" / "tsidedu"
    shutil.copytree(edition.PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__"))
    watched = {"submitted": c.submitted, "solutions": c.source, "package": package}
    before = {name: tree_hash(path) for name, path in watched.items()}
    results, real = {}, execute.execute_submission

    def recording(job):
        results[job.student] = real(job)
        return results[job.student]

    for module in (execute, jobs):                        # serial grading runs it from one of these
        module.execute_submission = recording
    try:
        rc, out = run_grade(c.root, package)
    finally:
        for module in (execute, jobs):
            module.execute_submission = real
    after = {name: tree_hash(path) for name, path in watched.items()}
    rows = {}
    if (c.root / "grades.csv").is_file():
        with open(c.root / "grades.csv", newline="") as f:
            rows = {r["student_id"]: r for r in csv.DictReader(f)}
    return SimpleNamespace(tmp=tmp, c=c, rc=rc, out=out, rows=rows, results=results, before=before, after=after,
                           left=[p for p in attack_processes() if p[2].startswith(sys.prefix)]   # not another clone's
                           + job_processes(), main_imported="tsidedu.__main__" in sys.modules)


def job_processes():
    """Processes of a grading job whose folder is gone (its job ended): a verdict process or kernel left behind.

    (Jobs of other grading runs on the machine are running: their folders exist.)
    """
    left = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            words = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        jobs = {w.split("/")[2] for w in words if w.startswith("/tmp/tsidedu-job-") and w.count("/") >= 2}
        if any(not os.path.isdir(f"/tmp/{job}") for job in jobs):
            left.append((int(pid), " ".join(words)[:120]))
    return left
