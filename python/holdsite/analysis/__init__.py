"""The paper's vision experiments (issue 6): angular bandwidth (Section VI-A-1, Table I,
Fig. 6), eigenfilters (Sections IV-B, VI-A-2), angle and magnitude error (Figs. 8–10) and the
cost model (Eq. 10). Each is a ``holdsite analyze ...`` command (see ``analysis.cli``)."""

from .window import CONNECTING_ROD, FIG6_SIZES, TABLE_I_SIZES, Window, parse_window

__all__ = ["CONNECTING_ROD", "FIG6_SIZES", "TABLE_I_SIZES", "Window", "parse_window"]
