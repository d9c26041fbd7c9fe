"""longline: a quadrotor carrying a cable-suspended load of unknown, changing mass.

Top-level package of the distribution: the shared pure math (``vec``, ``filters``), the
in-process simulator (``kernel``, ``sim``), sweeps, benchmarks, plots and the ``longline``
command line. The roles live in ``sitl_plant``, ``companion`` and ``mission``.
"""

__version__ = "0.1.0"
