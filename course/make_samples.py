"""Write the sample class course/submitted/<student>/NN_name/NN_name.ipynb (same as `make samples`).

    .venv/bin/python course/make_samples.py
It releases solutions/ afresh in a temporary folder; the students are described in
tsidedu.instructor.samples. The class is generated, not committed (course/.gitignore).
"""
from pathlib import Path

from tsidedu.instructor.samples import make_samples

if __name__ == "__main__":
    root = Path(__file__).resolve().parent
    for path in make_samples(root):
        print(path.relative_to(root.parent))
