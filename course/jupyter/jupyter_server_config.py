"""JupyterLab settings of the instructor's lab (`make lab`): this folder is its JUPYTER_CONFIG_DIR.

`make lab` starts the server in ``course/`` (so nbgrader's Formgrader and Validate read
``course/nbgrader_config.py``: the course's assignments, gradebook and execution limits)
and serves the whole repository, so ``solutions/``, ``lectures/`` and ``course/`` are all
in the file browser.
"""
from pathlib import Path

c = get_config()  # noqa: F821 (provided by traitlets when Jupyter loads this file)

REPO = Path(__file__).resolve().parents[2]

c.ServerApp.ip = "127.0.0.1"
c.ServerApp.open_browser = False
c.ServerApp.root_dir = str(REPO)
