"""Robustness of CB stations: small-signal sensitivities and Monte-Carlo studies.

`cbopt.robust.sensitivity` gives the exact first-order answer (eigenvalue and
lag sensitivities, the stable alpha interval by continuation);
`cbopt.robust.montecarlo` the study task ``robust`` and its summary;
`cbopt.robust.study` the ``cbopt robust`` question through the study runner and
the ``robustness`` report generator.
"""

__all__ = []
