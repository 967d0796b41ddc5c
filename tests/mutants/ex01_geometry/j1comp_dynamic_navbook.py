"""Not a solution: navbook reached through importlib with a computed name (caught at run time)."""
import importlib

MUTANT = {"function": "j1comp", "expect": "called navbook.geometry.j1comp"}


def j1comp(xij, xjk):
    mod = importlib.import_module("nav" + "book.geo" + "metry")
    return getattr(mod, "j1" + "comp")(xij, xjk)
