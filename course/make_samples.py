"""Regenerate the bundled sample class course/submitted/<student>/NN_name/NN_name.ipynb.

Run whenever a lecture changes (it releases solutions/ afresh in a temporary folder):
    .venv/bin/python course/make_samples.py
The students are described in tsidedu.course.make_samples; tests/test_course.py grades them
and fails when this folder is stale.
"""
from pathlib import Path

from tsidedu.course import make_samples

if __name__ == "__main__":
    root = Path(__file__).resolve().parent
    for path in make_samples(root):
        print(path.relative_to(root.parent))
