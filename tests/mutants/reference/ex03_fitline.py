"""Reference solution of exercise 3: navbook's own function (graded with allow_navbook)."""

from navbook.extraction import fit_line_polar

__all__ = ["fit_line_polar"]
