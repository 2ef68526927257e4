"""tsidedu: reference package of a Jupyter course on robot motion control.

One module per lecture, the notebook ``solutions/NN_name/NN_name.ipynb`` the single source:

========================  ==========================================  ===============================================
lecture (notebook)        module                                      deck
========================  ==========================================  ===============================================
00_trajectories           ``trajectory``                              Module 7, motion planning
01_dc_motor               ``motor``                                   Module 7, the DC motor and its control
02_second_order           ``response``                                Module 7; MEE5114 Lecture 12
03_lyapunov               ``lyapunov``                                Module 7, Lyapunov's method; Mathiassen
04_computed_torque        ``control.joint_space``                     Del Prete; Module 7, the 2R study; Mathiassen
05_operational_space      ``control.task_space``                      Mathiassen; MEE5114 Lecture 12; Schöner
06_hybrid_force_position  ``control.force``, ``contact``, ``plants``  Module 7, force and hybrid control; Schöner
07_qp_limits              ``qp`` (package), ``control.task_space``    Del Prete; MEE5114 Lecture 12
========================  ==========================================  ===============================================

Decks: Del Prete, *Joint-Space Control* (Optimization-based Robot Control, Univ. of Trento);
*MEE5114 Advanced Control for Robotics, Lecture 12: Robot Motion Control*; Schöner,
*Motor control*; *Robotics: Advanced Concepts & Analysis, Module 7: Motion Planning and
Control*; Mathiassen, *8. Motion control: centralized control*.

Shared by every lecture: ``robots`` (the :class:`~tsidedu.robots.Robot` interface, the
closed-form 2R and any pinocchio model), ``sim`` (the simulator), ``lecture`` (notebook
helpers: ``is_grading``, ``limits_for``), ``viz`` (viewers, plots, sliders), ``grading``
(the checks test cells call). ``qp`` is a package, one file per part: ``limits`` (a row function
per limit kind), ``program`` (the rows stacked), ``solve`` (``id_qp``, ``tsid_qp``), ``result``,
``controllers``. The vocabulary is in ``docs/conventions.md``.
"""
__version__ = "0.1.0"
