"""Controllers: the classical laws (zero, PD, LQR, nonlinear), trained policies, and their registry
(:mod:`fipwc_cli.controllers.registry`: name → schema, builder, kind). The interface is
:class:`fipwc_cli.controllers.base.Controller`."""
