"""``tsidedu similarity`` on a planted class: recall on copies, share of honest pairs flagged, time.

The planted set (:func:`planted`, also used by tests/test_similarity.py), on ``01_dc_motor`` and
``02_second_order``:

- *honest*: several genuinely different correct answers per exercise (:data:`HONEST`, written
  independently: other formulas, other intermediate variables, numpy instead of scalars), one
  student each;
- *pasted*: the package's own source of the reference (``inspect.getsource``), renamed to the
  exercise's function, pasted into the answer cell;
- *classmate*: an honest answer with its variables renamed, independent statements swapped and
  its comments rewritten.

Recall: planted copies flagged (a pasted source against its reference, a classmate's copy
against its original) / planted copies. False positives: honest pairs flagged / honest pairs
(honest answer vs honest answer of the same exercise, and honest answer vs the references).
Time: ``tsidedu similarity 01_dc_motor`` on a class of ``--students`` (300) submitted notebooks,
one answer per exercise each (honest variants with statements of the student's own, stubs):
the notebooks read, every pair compared, the page written; median of ``--repeat``.

    .venv/bin/python benchmarks/similarity.py [--students 300] [--repeat 3]
"""
from __future__ import annotations

import argparse
import inspect
import os
import random
import re
import statistics
import time
from pathlib import Path

import nbformat

from tsidedu.instructor import similarity

REPO = Path(__file__).resolve().parents[1]

#: independent correct answers per (lecture, exercise): bodies below the stub's def line and docstring
HONEST = {
    ("01_dc_motor", "dc_motor_coefficients"): [
        "J = Jm + n**2 * Jl\nF = fm + n**2 * fl + Kt * Kg / Ra\nK = Kt / Ra\nreturn J, F, K",
        "return (Jm + Jl * n * n, fm + fl * n * n + Kg * Kt / Ra, Kt / Ra)",
        "gear2 = n ** 2\ninertia = Jm + gear2 * Jl\nviscous = fm + gear2 * fl\nemf_damping = Kt * Kg / Ra\n"
        "gain = Kt / Ra\nreturn inertia, viscous + emf_damping, gain",
        "coeffs = np.array([1.0, n**2])\nJ = float(coeffs @ np.array([Jm, Jl]))\n"
        "F = float(coeffs @ np.array([fm, fl])) + Kt * Kg / Ra\nreturn J, F, Kt / Ra",
    ],
    ("01_dc_motor", "dc_zoh"): [
        "A, B = np.atleast_2d(A), np.atleast_2d(B)\nn, m = B.shape\nblock = np.zeros((n + m, n + m))\n"
        "block[:n, :n], block[:n, n:] = A, B\nE = expm(block * Ts)\nreturn E[:n, :n], E[:n, n:]",
        "A = np.asarray(A, dtype=float)\nB = np.asarray(B, dtype=float).reshape(A.shape[0], -1)\n"
        "M = np.block([[A, B], [np.zeros((B.shape[1], A.shape[0] + B.shape[1]))]])\n"
        "Phi = expm(M * Ts)\nk = A.shape[0]\nreturn Phi[:k, :k], Phi[:k, k:]",
        "from scipy.integrate import quad_vec\nA = np.atleast_2d(A)\nAd = expm(A * Ts)\n"
        "integral, _ = quad_vec(lambda s: expm(A * s), 0.0, Ts)\nreturn Ad, integral @ np.atleast_2d(B)",
        "A = np.atleast_2d(np.array(A, float))\nB = np.atleast_2d(np.array(B, float))\n"
        "rows = np.hstack([A, B]) * Ts\naug = np.vstack([rows, np.zeros((B.shape[1], rows.shape[1]))])\n"
        "out = expm(aug)\nsize = len(A)\nreturn out[:size, :size], out[:size, size:]",
    ],
    ("01_dc_motor", "dc_kp_for_damping"): [
        "J, f = Jm + n**2 * Jl, fm + n**2 * fl\na2, a1 = J * La, J * Ra + f * La\n"
        "return (a1**2 / (4 * zeta**2 * a2) - f * Ra - Kt * Kg) / Kt",
        "inertia = Jm + Jl * n * n\nfriction = fm + fl * n * n\nb = inertia * Ra + friction * La\n"
        "c_max = b * b / (4.0 * zeta * zeta * inertia * La)\nreturn (c_max - friction * Ra - Kt * Kg) / Kt",
        "from scipy.optimize import brentq\nJ = Jm + n**2 * Jl\nf = fm + n**2 * fl\n\n"
        "def damping(Kp):\n    a, b, c = J * La, J * Ra + f * La, f * Ra + Kt * Kg + Kt * Kp\n"
        "    return b / (2.0 * np.sqrt(a * c)) - zeta\n\n"
        "hi = 1.0\nwhile damping(hi) > 0:\n    hi *= 2.0\nreturn brentq(damping, 0.0, hi, xtol=1e-12)",
        "J = Jm + n**2 * Jl\nf = fm + n**2 * fl\nwn_times = (J * Ra + f * La) / (2 * zeta * J * La)\n"
        "c = wn_times**2 * J * La\nreturn float((c - f * Ra - Kt * Kg) / Kt)",
    ],
    ("01_dc_motor", "dc_position_wn_zeta"): [
        "wn = np.sqrt(K * Kp / J)\nzeta = F / (2.0 * np.sqrt(J * K * Kp))\nreturn wn, zeta",
        "w = (K * Kp / J) ** 0.5\nreturn w, F / (2 * J * w)",
        "poles = np.roots([J, F, K * Kp])\nwn = float(np.sqrt(np.prod(poles).real))\n"
        "zeta = float(-np.sum(poles).real / (2 * wn))\nreturn wn, zeta",
        "import math\nomega = math.sqrt(K * Kp / J)\ndamping = (F / J) / (2.0 * omega)\nreturn omega, damping",
    ],
    ("01_dc_motor", "dc_pd_position_gains"): [
        "Kp = J * wn**2 / K\nKd = (2.0 * zeta * wn * J - F) / K\nreturn Kp, Kd",
        "return wn * wn * J / K, (2 * zeta * wn * J - F) / K",
        "a0 = J * wn**2\na1 = 2.0 * J * zeta * wn\nKp = a0 / K\nKd = (a1 - F) / K\nreturn Kp, Kd",
        "target = np.array([2 * zeta * wn, wn**2])\nKd, Kp = (target * J - np.array([F, 0.0])) / K\n"
        "return float(Kp), float(Kd)",
    ],
    ("01_dc_motor", "dc_euler_step_limit"): [
        "lam = np.linalg.eigvals(np.atleast_2d(A))\nreturn float(np.min(-2.0 * lam.real / np.abs(lam) ** 2))",
        "eigs = np.linalg.eigvals(np.asarray(A, dtype=float).reshape(len(np.atleast_1d(A)), -1))\n"
        "limits = [-2 * e.real / (e.real**2 + e.imag**2) for e in eigs]\nreturn min(limits)",
        "from scipy.optimize import brentq\nA = np.atleast_2d(A)\nI = np.eye(len(A))\n\n"
        "def radius(Ts):\n    return np.max(np.abs(np.linalg.eigvals(I + A * Ts))) - 1.0\n\n"
        "hi = 1e-6\nwhile radius(hi) < 0:\n    hi *= 1.5\nreturn brentq(radius, hi / 1.5, hi, xtol=1e-15)",
        "best = np.inf\nfor s in np.linalg.eig(np.atleast_2d(A))[0]:\n"
        "    best = min(best, -2.0 * np.real(s) / abs(s) ** 2)\nreturn float(best)",
    ],
    ("02_second_order", "so_overshoot"): [
        "if zeta >= 1.0:\n    return 0.0\nreturn float(np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2)))",
        "import math\nreturn 0.0 if zeta >= 1 else math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))",
        "from scipy.signal import step, lti\nt, y = step(lti([1.0], [1.0, 2 * zeta, 1.0]), N=20000, "
        "T=np.linspace(0, 40, 20000))\nreturn max(float(y.max()) - 1.0, 0.0)",
    ],
    ("02_second_order", "so_zeta_from_overshoot"): [
        "ln_Mp = np.log(Mp)\nreturn float(-ln_Mp / np.sqrt(np.pi**2 + ln_Mp**2))",
        "a = (np.log(Mp) / np.pi) ** 2\nreturn float(np.sqrt(a / (1.0 + a)))",
        "from scipy.optimize import brentq\nreturn brentq(lambda z: np.exp(-z * np.pi / np.sqrt(1 - z * z)) - Mp, "
        "1e-9, 1 - 1e-12)",
    ],
    ("02_second_order", "so_settling_time"): [
        "return float(-np.log(tol) / (zeta * wn))",
        "sigma = zeta * wn\nreturn np.log(1.0 / tol) / sigma",
        "import math\ndecay = wn * zeta\nreturn -math.log(tol) / decay",
    ],
}

#: (lecture, exercise): the package reference a student pastes
PASTED = {
    ("01_dc_motor", "dc_pd_position_gains"): "tsidedu.response.pd_gains",
    ("02_second_order", "so_overshoot"): "tsidedu.response.overshoot",
    ("02_second_order", "so_zeta_from_overshoot"): "tsidedu.response.zeta_from_overshoot",
    ("02_second_order", "so_settling_time"): "tsidedu.response.settling_time",
}

#: (lecture, exercise, honest variant): (renames, pair of statement lines swapped) of a classmate's copy
DISGUISED = {
    ("01_dc_motor", "dc_motor_coefficients", 0): ({"J": "inertia_total", "F": "damp", "K": "gain"}, (1, 2)),
    ("01_dc_motor", "dc_motor_coefficients", 2): ({"gear2": "nn", "inertia": "Jtot", "viscous": "visc"}, (2, 3)),
    ("01_dc_motor", "dc_zoh", 0): ({"block": "big", "E": "expo", "n": "ns", "m": "ni"}, None),
    ("01_dc_motor", "dc_zoh", 1): ({"M": "aug", "Phi": "F", "k": "nx"}, (3, 4)),
    ("01_dc_motor", "dc_kp_for_damping", 1): ({"inertia": "Jeq", "friction": "feq", "b": "mid"}, (0, 1)),
    ("01_dc_motor", "dc_kp_for_damping", 2): ({"damping": "zeta_of", "hi": "upper", "J": "Jt", "f": "ft"}, (1, 2)),
    ("01_dc_motor", "dc_position_wn_zeta", 2): ({"poles": "roots", "wn": "w_n", "zeta": "z"}, None),
    ("01_dc_motor", "dc_pd_position_gains", 2): ({"a0": "c0", "a1": "c1", "Kp": "P", "Kd": "D"}, (0, 1)),
    ("01_dc_motor", "dc_euler_step_limit", 2): ({"radius": "rho", "hi": "ts", "I": "eye"}, (0, 1)),
    ("01_dc_motor", "dc_euler_step_limit", 3): ({"best": "smallest", "s": "lam"}, None),
    ("02_second_order", "so_zeta_from_overshoot", 1): ({"a": "r"}, None),
    ("02_second_order", "so_overshoot", 2): ({"t": "time", "y": "resp"}, None),
}


def stubs(lecture):
    """``{grade_id: (def line, docstring line)}`` of a lecture's release."""
    nb = nbformat.read(REPO / "lectures" / lecture / f"{lecture}.ipynb", as_version=4)
    return {g: src.split("\n")[:2] for g, src in similarity.answers(nb).items()}


def cell(stub, body, comment="# my answer"):
    """An answer cell: the stub's def line and docstring, a comment, the body indented."""
    return "\n".join([*stub, "    " + comment, *("    " + line if line else "" for line in body.split("\n"))])


def disguise(body, renames, swap):
    """A classmate's copy: identifiers renamed (whole words), two statement lines swapped."""
    for old, new in renames.items():
        body = re.sub(rf"\b{re.escape(old)}\b", new, body)
    lines = body.split("\n")
    if swap:
        i, j = swap
        lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines)


def pasted(stub, dotted):
    """The package's source of ``dotted``, renamed to the exercise's function, pasted in the cell."""
    module, name = dotted.rsplit(".", 1)
    source = inspect.getsource(getattr(__import__(module, fromlist=[name]), name))
    own = re.match(r"def (\w+)", stub[0]).group(1)
    return f"from {module} import *\n" + source.replace(f"def {name}(", f"def {own}(", 1)


def planted():
    """``{lecture: ({student: {grade_id: source}}, [(student, other, kind)] planted copies)}``."""
    out = {}
    for (lecture, exercise), bodies in HONEST.items():
        by_student, copies = out.setdefault(lecture, ({}, []))
        stub = stubs(lecture)[exercise]
        for i, body in enumerate(bodies):
            by_student.setdefault(f"honest_{exercise}_{i}", {})[exercise] = cell(stub, body)
        for (lec, ex, i), (renames, swap) in DISGUISED.items():
            if (lec, ex) == (lecture, exercise):
                student = f"copy_{exercise}_{i}"
                by_student[student] = {exercise: cell(stub, disguise(bodies[i], renames, swap), "# done")}
                copies.append((student, f"honest_{exercise}_{i}", "classmate"))
        if (lecture, exercise) in PASTED:
            student = f"paste_{exercise}"
            by_student[student] = {exercise: pasted(stub, PASTED[(lecture, exercise)])}
            copies.append((student, similarity.REFERENCE + PASTED[(lecture, exercise)], "pasted"))
    return out


def measure():
    """``(recall, flagged honest pairs, honest pairs, missed copies, flagged honest)`` on :func:`planted`."""
    from tsidedu.instructor.course import load

    c = load(REPO / "course")
    found, planted_total, honest_flagged, honest_total, missed, wrong = 0, 0, 0, 0, [], []
    for lecture, (by_student, copies) in planted().items():
        release = nbformat.read(c.notebook(c.release, lecture), as_version=4)
        defined = {n for a in by_student.values() for s in a.values() for n in re.findall(r"^def (\w+)", s, re.M)}
        pairs = similarity.compare(lecture, by_student, similarity.reference_sources(lecture, defined),
                                   similarity.boilerplate(release))
        flagged = {(p.a, p.b) for p in pairs if p.flagged} | {(p.b, p.a) for p in pairs if p.flagged}
        for student, other, kind in copies:
            planted_total += 1
            if (student, other) in flagged:
                found += 1
            else:
                missed.append((lecture, student, other, kind))
        honest = [s for s in by_student if s.startswith("honest_")]
        refs = similarity.reference_sources(lecture, defined)
        for i, a in enumerate(honest):
            ex = next(iter(by_student[a]))
            others = [b for b in honest[i + 1:] if ex in by_student[b]] + [similarity.REFERENCE + r for r in refs]
            for b in others:
                honest_total += 1
                if (a, b) in flagged:
                    honest_flagged += 1
                    wrong.append((lecture, a, b))
    return found / planted_total, honest_flagged, honest_total, missed, wrong


#: statements students add to their own answers (a print, a check): the timing class's answers all differ
NOISE = ["print({})", "assert {} > 0", "tmp = {} * 1.0", "scale = {}", "_ = np.ones({})", "debug = {} < 0"]


def timing_class(n_students, seed=0):
    """A class of ``n_students`` answering every ``01_dc_motor`` exercise: honest variants (the
    solution where no variant is written) with up to two statements of the student's own inserted,
    and untouched stubs, drawn at random."""
    rng = random.Random(seed)
    lecture = "01_dc_motor"
    sol = similarity.answers(nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4))
    release = similarity.answers(nbformat.read(REPO / "lectures" / lecture / f"{lecture}.ipynb", as_version=4))
    st = stubs(lecture)
    by_student = {}
    for k in range(n_students):
        answered = {}
        for ex in (g for g in sol if g in release):      # the exercises of both (a release may lag)
            bodies = HONEST.get((lecture, ex))
            roll = rng.random()
            if roll < 0.1:
                answered[ex] = release[ex]
            else:
                body = rng.choice(bodies) if bodies else "\n".join(
                    line[4:] for line in sol[ex].split("\n")[2:] if "###" not in line)
                lines = body.split("\n")
                for _ in range(rng.randrange(3)):        # a student's own checks: every answer differs
                    lines.insert(rng.randrange(len(lines)), rng.choice(NOISE).format(rng.randrange(1, 99)))
                answered[ex] = cell(st[ex], "\n".join(lines))
        by_student[f"s{k:03d}"] = answered
    return lecture, by_student


def timed_command(by_student, lecture, repeat):
    """``(median wall s, median CPU s, flagged pairs)`` of ``tsidedu similarity lecture`` on a temporary
    course holding ``by_student``'s answers as submitted notebooks (read, compared, page written)."""
    import contextlib
    import io
    import sys
    import tempfile

    sys.path.insert(0, str(REPO / "tests"))
    from instructor_course import course, submit

    with tempfile.TemporaryDirectory(prefix="tsidedu-similarity-bench-") as tmp:
        c = course(tmp, [lecture])
        for student, answered in by_student.items():
            submit(c, student, lecture, answered)
        times, cpu = [], []
        for _ in range(repeat):
            start, start_cpu = time.perf_counter(), time.process_time()
            with contextlib.redirect_stdout(io.StringIO()) as out:
                similarity.similarity(c.root, [lecture])
            times.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
        flagged = int(re.search(r"(\d+) flagged pair", out.getvalue()).group(1))
    return statistics.median(times), statistics.median(cpu), flagged


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--students", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    recall, fp, honest, missed, wrong = measure()
    print(f"planted set: recall {recall:.2f} (target >= 0.9); honest pairs flagged {fp}/{honest} = "
          f"{fp / honest:.1%} (target <= 5 %)")
    for m in missed:
        print(f"  missed: {m}")
    for w in wrong:
        print(f"  honest pair flagged: {w}")
    lecture, by_student = timing_class(args.students)
    load_before = os.getloadavg()[0]
    wall, cpu, flagged = timed_command(by_student, lecture, args.repeat)
    print(f"time: `tsidedu similarity {lecture}` on {args.students} submitted notebooks "
          f"({len(next(iter(by_student.values())))} exercises each): median {wall:.1f} s wall of {args.repeat} "
          f"(target < 60 s), CPU {cpu:.1f} s; {flagged} flagged pairs; load average {load_before:.1f} before, "
          f"{os.getloadavg()[0]:.1f} after, on {len(os.sched_getaffinity(0))} cores")


if __name__ == "__main__":
    main()
