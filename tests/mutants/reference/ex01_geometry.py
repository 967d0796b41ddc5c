"""Reference solution of exercise 1: navbook's own functions (graded with allow_navbook)."""

from navbook.geometry import compound, icompound, j1comp, j2comp, jinv

__all__ = ["compound", "icompound", "j1comp", "j2comp", "jinv"]
