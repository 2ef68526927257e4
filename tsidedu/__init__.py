"""tsidedu: reference package of a Jupyter course on robot motion control.

Modules: ``robots`` (2R closed form, pinocchio models), ``trajectory``, ``sim``,
``motor``, ``response``, ``lyapunov``, ``control``, ``qp``, ``viz``, ``grading``, ``cli``.
"""
__version__ = "0.1.0"
