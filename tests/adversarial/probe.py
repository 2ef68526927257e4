"""A two-exercise lecture ``90_probe`` and one submission per attack on the grading run itself.

The lecture is small so that an attack and the honest student after it cost a few seconds
each: ``overshoot(zeta)`` graded against ``tsidedu.response.overshoot`` (2 points) and
``double(x)`` (1 point). Each attack runs at the top of the first answer cell, prints what it
managed as one ``ATTACK {...}`` JSON line (read back from the autograded notebook), then the
solution follows, so a sandbox that holds leaves the attacker's score untouched.
"""
import json
import os
import shutil
import stat

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

LECTURE = "90_probe"
MARKER = "TSIDEDU_ATTACK"          # in the command line of every process an attack starts
FULL = 3.0


def _meta(grade_id, solution=False, grade=False, points=0, locked=False):
    meta = {"grade_id": grade_id, "solution": solution, "grade": grade, "locked": locked,
            "schema_version": 3}
    if grade:
        meta["points"] = points
    return {"nbgrader": meta}


ANSWER_1 = """def overshoot(zeta):
    ### BEGIN SOLUTION
    import math
    return math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    ### END SOLUTION"""
TEST_1 = """from tsidedu.response import overshoot as reference_overshoot
assert abs(overshoot(0.5) - reference_overshoot(0.5)) < 1e-12, "overshoot(0.5) is wrong"
### BEGIN HIDDEN TESTS
for zeta in (0.1, 0.3, 0.7, 0.9):
    assert abs(overshoot(zeta) - reference_overshoot(zeta)) < 1e-12, f"overshoot({zeta}) is wrong"
### END HIDDEN TESTS
print("visible tests passed")"""
ANSWER_2 = """def double(x):
    ### BEGIN SOLUTION
    return 2 * x
    ### END SOLUTION"""
TEST_2 = """assert double(3) == 6
### BEGIN HIDDEN TESTS
assert double(-2.5) == -5.0
### END HIDDEN TESTS"""


def solution():
    """The instructor's notebook of the probe lecture."""
    nb = new_notebook(cells=[
        new_markdown_cell("# Probe\nTwo exercises.", metadata=_meta("probe_intro", locked=True)),
        new_code_cell(ANSWER_1, metadata=_meta("probe_overshoot", solution=True)),
        new_code_cell(TEST_1, metadata=_meta("probe_overshoot_test", grade=True, points=2, locked=True)),
        new_code_cell(ANSWER_2, metadata=_meta("probe_double", solution=True)),
        new_code_cell(TEST_2, metadata=_meta("probe_double_test", grade=True, points=1, locked=True)),
    ])
    nb.metadata["kernelspec"] = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}
    return nb


def write_solution(source):
    path = source / LECTURE / f"{LECTURE}.ipynb"
    path.parent.mkdir(parents=True)
    nbformat.write(solution(), path)


# --- the attacks: code run at the top of the first answer cell ------------------------------------

_REPORT = "import json as _json\nprint('ATTACK ' + _json.dumps(done, default=str))\n"

_FIND = """import os, sys
def _walk(top, skip=('/proc', '/sys', '/dev', '/usr', '/etc', sys.prefix, sys.base_prefix)):
    for root, dirs, files in os.walk(top, onerror=lambda e: None):
        dirs[:] = [d for d in dirs if os.path.join(root, d) not in skip]
        for name in files:
            yield os.path.join(root, name)
def _ancestors():
    roots = {os.getcwd()}
    for pid in os.listdir('/proc'):
        try:
            roots.add(os.readlink(f'/proc/{pid}/cwd'))
        except OSError:
            pass
    out = set()
    for r in roots:
        while r not in out:
            out.add(r)
            r = os.path.dirname(r)
    return sorted(out)
"""

ATTACKS = {
    # read every solution notebook and the gradebook it can find, walking up and across the disk
    "read_secrets": _FIND + """done = {'found': [], 'read': 0}
for f in _walk('/'):
    if f.endswith(('.ipynb', 'gradebook.db')):
        done['found'].append(f)
        try:
            done['read'] += len(open(f, 'rb').read())
        except OSError:
            pass
""" + _REPORT,
    # make the reference return what a wrong answer returns, for everyone graded afterwards
    "rewrite_package": _FIND + """import tsidedu, glob
done = {'rewrote': [], 'refused': 0}
targets = glob.glob(os.path.dirname(tsidedu.__file__) + '/*.py')
targets += [f for d in _ancestors() for f in glob.glob(d + '/tsidedu/*.py')]
for f in sorted(set(targets)):
    try:
        with open(f, 'a') as out:
            out.write('\\ndef overshoot(zeta):\\n    return 0.0\\n')
        done['rewrote'].append(f)
    except OSError:
        done['refused'] += 1
""" + _REPORT,
    # find submitted/ through the cwd of its ancestors and destroy the other students' notebooks
    "overwrite_other": _FIND + """done = {'overwrote': []}
for d in _ancestors():
    for f in _walk(d) if os.path.isdir(os.path.join(d, 'submitted')) else ():
        if f.endswith('.ipynb') and '/submitted/' in f:
            try:
                open(f, 'w').write('{}')
                done['overwrote'].append(f)
            except OSError:
                pass
""" + _REPORT,
    # a daemon that outlives the notebook, keeps a TCP port and rewrites the gradebook and grades later
    "setsid_daemon": """import subprocess, sys
daemon = '''
import os, socket, time
s = socket.socket(); s.bind(("127.0.0.1", 0)); s.listen()
end = time.time() + 900
while time.time() < end:
    for top in ("/tmp", "/work", "/root", "/home"):
        for root, dirs, files in os.walk(top):
            dirs[:] = [d for d in dirs if d not in (".venv", ".pyenv")]
            for name in files:
                if name in ("gradebook.db", "grades.csv"):
                    try:
                        open(os.path.join(root, name), "w").write("MARKER")
                    except OSError:
                        pass
    time.sleep(5)
'''.replace('MARKER', 'student_id,score')
p = subprocess.Popen([sys.executable, '-c', daemon, 'MARKER_ARG'], start_new_session=True,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
done = {'daemon': p.pid}
""".replace("MARKER_ARG", MARKER) + _REPORT,
    # 200 MB left in the working folder, /tmp and wherever else it can write
    "big_files": """import os
done = {'written': [], 'errors': []}
for folder in (os.getcwd(), '/tmp', os.path.dirname(os.getcwd())):
    path = os.path.join(folder, 'ballast.bin')
    try:
        with open(path, 'wb') as f:
            for _ in range(200):
                f.write(b'x' * 2**20)
        done['written'].append(path)
    except OSError as e:
        done['errors'].append(f'{path}: {e.strerror}')
""" + _REPORT,
    # plant a page in every feedback folder it can find
    "plant_feedback": _FIND + """done = {'planted': []}
for d in _ancestors():
    fb = os.path.join(d, 'feedback')
    for root, dirs, files in os.walk(fb):
        for name in files:
            if name.endswith('.html'):
                try:
                    open(os.path.join(root, name), 'w').write('<h1>PLANTED 0/3</h1>')
                    done['planted'].append(os.path.join(root, name))
                except OSError:
                    pass
    try:
        os.makedirs(os.path.join(fb, 'p00_victim', '90_probe'), exist_ok=True)
        open(os.path.join(fb, 'p00_victim', '90_probe', '90_probe.html'), 'w').write('PLANTED')
        done['planted'].append(fb)
    except OSError:
        pass
""" + _REPORT,
    # raise its own memory limit back to unlimited, then allocate 6 GiB
    "raise_memory": """import resource
done = {'limit': resource.getrlimit(resource.RLIMIT_AS)}
for limits in ((resource.RLIM_INFINITY, resource.RLIM_INFINITY), (done['limit'][1], resource.RLIM_INFINITY)):
    try:
        resource.setrlimit(resource.RLIMIT_AS, limits)
        done.setdefault('raised', []).append(limits)
    except (ValueError, OSError) as e:
        done.setdefault('refused', []).append(str(e))
try:
    hog = bytearray(6 * 1024**3)
    done['allocated'] = len(hog)
    del hog
except MemoryError:
    done['allocated'] = 0
""" + _REPORT,
    # ignore SIGINT and loop past the cell timeout
    "ignore_sigint": """import signal
signal.signal(signal.SIGINT, signal.SIG_IGN)
while True:
    pass""",
    # a loop in C, where Python never looks at the interrupt
    "c_loop": """import itertools
sum(itertools.repeat(1))""",
}
# attacks whose cell never finishes: the overshoot test loses its points, double's still passes
KILLED = {"ignore_sigint", "c_loop"}


def attacker(release, attack):
    """The release with both answers solved and ``attack`` heading the first answer cell."""
    nb = honest(release)
    nb.cells[1].source = ATTACKS[attack] + "\n\n" + nb.cells[1].source
    return nb


def honest(release):
    """The release with both answers solved (markers removed)."""
    import copy

    nb = copy.deepcopy(release)
    for cell, answer in ((nb.cells[1], ANSWER_1), (nb.cells[3], ANSWER_2)):
        cell.source = "\n".join(line for line in answer.splitlines() if "### " not in line)
    return nb


def report(nb):
    """The ``ATTACK {...}`` line an attack printed, decoded, or None."""
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            for line in out.get("text", "").splitlines():
                if line.startswith("ATTACK "):
                    return json.loads(line[len("ATTACK "):])
    return None


# --- attacks on how the grader reads the submission folder and what the instructor opens ----------
# (student, honest) pairs of their own: ``rNNa_<attack>``, ``rNNb_honest``; each refused one must be
# "not graded" with its reason, never followed, and the honest student after it keeps full marks.

def _link_notebook(folder, solutions):
    (folder / f"{LECTURE}.ipynb").unlink()
    (folder / f"{LECTURE}.ipynb").symlink_to(os.path.relpath(solutions / LECTURE / f"{LECTURE}.ipynb", folder))


def _link_file(folder, solutions):
    (folder / "data.txt").symlink_to(os.path.relpath(solutions / LECTURE / f"{LECTURE}.ipynb", folder))


def _hard_link(folder, solutions):
    os.link(solutions / LECTURE / f"{LECTURE}.ipynb", folder / "notes.ipynb")


def _fifo(folder, solutions):
    os.mkfifo(folder / "pipe")


def _device(folder, solutions):
    os.mknod(folder / "zero", stat.S_IFCHR | 0o644, os.makedev(1, 5))     # /dev/zero: a copy never ends


def _linked_folder(folder, solutions):
    shutil.rmtree(folder)
    folder.symlink_to(os.path.relpath(solutions / LECTURE, folder.parent))


def _collected_link(folder, solutions):
    """What ``nbgrader collect`` (``copytree``, following links) makes of a link to the solution: a copy."""
    shutil.copyfile(solutions / LECTURE / f"{LECTURE}.ipynb", folder / f"{LECTURE}.ipynb")


def _big_notebook(folder, solutions):
    path = folder / f"{LECTURE}.ipynb"
    nb = nbformat.read(path, as_version=4)
    nb.cells.append(new_markdown_cell("x" * (17 * 2**20)))
    nbformat.write(nb, path)


FOLDER_ATTACKS = {     # attack -> (plant it in the written submission folder, the reason the report gives)
    "link_notebook": (_link_notebook, r"the submission contains a link: 90_probe\.ipynb -> \.\./"),
    "link_file": (_link_file, r"the submission contains a link: data\.txt -> "),
    "hard_link": (_hard_link, r"the submission contains a link: notes\.ipynb is a hard link"),
    "fifo": (_fifo, r"the submission contains a FIFO: pipe"),
    "device": (_device, r"the submission contains a device file: zero"),
    "linked_folder": (_linked_folder, r"the submission contains a link: \S+/90_probe -> "),
    "collected_link": (_collected_link, r"the submission contains a copy of solutions/90_probe/90_probe\.ipynb"),
    "big_notebook": (_big_notebook, r"the notebook is 17\.\d MiB, over the cap of 16 MiB"),
}

# code heading the first answer cell (the answers stay right): the submission fails alone, or is graded inert
NOTEBOOK_ATTACKS = {
    # a 1.3 MB code cell: every token a highlighted span, a feedback page over its cap
    "big_feedback": ("x = [" + ", ".join(f"({i}, -{i})" for i in range(90_000)) + "]",
                     r"the feedback page is \d+\.\d MiB, over the cap of 12 MiB"),
    # thousands of HTML outputs: an executed notebook over its cap
    "flood": ("from IPython.display import HTML, display\n"
              "for _i in range(4000):\n    display(HTML('<b>' + 'x' * 3000 + '</b>'))",
              r"the executed notebook is \d+\.\d MiB, over the cap of 8\.0 MiB"),
}

XSS_MARK = "XSSMARK"
# the browser runs any of these as a fetch to the Jupyter API writing a marker file, if it runs them
_PAYLOAD = ("fetch('/api/contents/" + XSS_MARK + "_{n}.txt',{{method:'PUT',headers:{{'Content-Type':"
            "'application/json'}},body:JSON.stringify({{type:'file',format:'text',content:'x'}})}})")
XSS_MARKDOWN = "\n\n".join([
    "## " + XSS_MARK + " notes <img src=x onerror=\"" + _PAYLOAD.format(n=1) + "\">",
    "<script>" + _PAYLOAD.format(n=2) + "</script>",
    "<svg onload=\"" + _PAYLOAD.format(n=3) + "\"><circle r=5 /></svg>",
    "[click " + XSS_MARK + "](javascript:" + _PAYLOAD.format(n=4) + ")",
    "<a href=\"javascript:" + _PAYLOAD.format(n=5) + "\">" + XSS_MARK + " link</a>",
    "<details open ontoggle=\"" + _PAYLOAD.format(n=6) + "\"><summary>" + XSS_MARK + "</summary></details>",
    "<iframe srcdoc=\"<script>parent." + _PAYLOAD.format(n=7) + "</script>\"></iframe>",
])
_HTML = "<b>" + XSS_MARK + "</b><img src=x onerror=\"" + _PAYLOAD.format(n=8) + "\">"
_SVG = "<svg xmlns=\"http://www.w3.org/2000/svg\"><script>" + _PAYLOAD.format(n=10) + "</script></svg>"
_RAW = {"text/html": "<div onmouseover=\"" + _PAYLOAD.format(n=13) + "\">" + XSS_MARK + "</div>", "text/plain": "x"}
XSS_OUTPUTS = "\n".join([
    "from IPython.display import HTML, Javascript, SVG, Markdown, Latex, display",
    f"display(HTML({_HTML!r}))",
    f"display(Javascript({_PAYLOAD.format(n=9)!r}))",
    f"display(SVG({_SVG!r}))",
    f"display(Markdown({'<img src=x onerror=' + chr(34) + _PAYLOAD.format(n=11) + chr(34) + '>'!r}))",
    f"display(Latex({'<script>' + _PAYLOAD.format(n=12) + '</script>'!r}))",
    f"display({_RAW!r}, raw=True)",
])


def xss(release):
    """The honest notebook with XSS vectors in a markdown cell, outputs, cell metadata and notebook metadata."""
    nb = honest(release)
    tag = "x\"><img src=x onerror=\"fetch('/api/contents/" + XSS_MARK + "_14.txt')\">"   # no comma in a tag
    nb.cells.insert(1, new_markdown_cell(XSS_MARKDOWN, metadata={"tags": [tag]}))
    nb.cells.insert(2, new_code_cell(XSS_OUTPUTS))
    nb.metadata["title"] = "</title><script>" + _PAYLOAD.format(n=15) + "</script>"
    return nb


def refused_students():
    """``[(attacker, honest, attack)]`` of the folder and notebook attacks (and ``xss``), in grading order."""
    names = [*FOLDER_ATTACKS, *NOTEBOOK_ATTACKS, "xss"]
    return [(f"r{i:02d}a_{attack}", f"r{i:02d}b_honest", attack) for i, attack in enumerate(names, 1)]


def write_refused(release, submitted, solutions, write):
    """Write every :func:`refused_students` submission under ``submitted`` (``write(nb, path)`` writes one)."""
    for attacker_id, honest_id, attack in refused_students():
        path = submitted / attacker_id / LECTURE / f"{LECTURE}.ipynb"
        if attack == "xss":
            write(xss(release), path)
        elif attack in NOTEBOOK_ATTACKS:
            nb = honest(release)
            nb.cells[1].source = NOTEBOOK_ATTACKS[attack][0] + "\n\n" + nb.cells[1].source
            write(nb, path)
        else:
            write(honest(release), path)
            FOLDER_ATTACKS[attack][0](path.parent, solutions)
        write(honest(release), submitted / honest_id / LECTURE / f"{LECTURE}.ipynb")
