"""One registry pattern for every extension point: feature types, robot types, extractors.

A :class:`Registry` maps names to objects (classes, functions) and behaves the same for
all of them:

- **one case rule**: names are compared with surrounding white space removed and case
  folded, so ``'ExtractLines'``, ``' extractlines '`` and ``'extractlines'`` are one name;
- **duplicates are an error** (:class:`DuplicateNameError`) unless ``replace=True``.
  Registering the very same object again is not a duplicate, nor is a new version of it
  — an object with the same ``__module__`` and ``__qualname__``, as a re-run notebook
  cell or a reloaded module makes;
- **one lookup error** (:class:`UnknownNameError`, a ``KeyError``) whose message names
  the unknown name, suggests the closest known one and lists them all;
- :meth:`Registry.names` lists the names as they were registered.

The owners create one each: :data:`navbook.features` (feature ``kind`` → class),
:data:`navbook.robots` (robot ``kind`` → class), :data:`navbook.extraction` (setup
``extractionfnc`` → function). An owner whose errors must be input errors of a setup file
passes a subclass of :class:`UnknownNameError` as ``lookup_error``.

This module is on the bottom floor: it imports nothing from navbook.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Generic, TypeVar

__all__ = ["Registry", "RegistryError", "DuplicateNameError", "UnknownNameError"]

T = TypeVar("T")
_MISSING: Any = object()


class RegistryError(Exception):
    """Base of the errors a :class:`Registry` raises."""

    # KeyError's str() is the repr of its argument (quoted); registry messages are text.
    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class DuplicateNameError(RegistryError, ValueError):
    """A name that is taken by another object (register with ``replace=True``)."""


class UnknownNameError(RegistryError, KeyError):
    """A name no object is registered under; the message suggests the closest one.

    Attributes
    ----------
    name : str
        The name looked up.
    known : list of str
        The registered names.
    """

    def __init__(self, message: str, *, name: str = "", known: list[str] | None = None
                 ) -> None:
        super().__init__(message)
        self.name = name
        self.known = list(known or [])


def _same_definition(a: object, b: object) -> bool:
    """Whether ``b`` is ``a`` or a re-definition of it (same module and qualified name)."""
    if a is b:
        return True
    ma, qa = getattr(a, "__module__", None), getattr(a, "__qualname__", None)
    return (qa is not None and ma is not None and type(a) is type(b)
            and ma == getattr(b, "__module__", None) and qa == getattr(b, "__qualname__", None))


class Registry(Generic[T]):
    """Names → objects, with one duplicate rule, one case rule and one lookup error.

    Parameters
    ----------
    what : str
        What the names name, for messages (``'feature type'``, ``'extraction function'``).
    lookup_error : type, optional
        The error :meth:`get` raises: :class:`UnknownNameError` or a subclass of it. It is
        called as ``lookup_error(message, name=..., known=...)`` (a subclass that is also
        a :class:`navbook.io.NavbookInputError`, say, overrides ``__init__`` to accept
        these keywords).

    Examples
    --------
    >>> shapes = Registry("shape")
    >>> shapes.register("Circle", 1)
    1
    >>> shapes.get(" circle ")
    1
    >>> try:
    ...     shapes.get("circel")
    ... except UnknownNameError as e:
    ...     print(e)
    unknown shape 'circel' (did you mean 'Circle'?); known: Circle
    """

    def __init__(self, what: str, *, lookup_error: type[UnknownNameError] = UnknownNameError
                 ) -> None:
        if not (isinstance(lookup_error, type) and issubclass(lookup_error, UnknownNameError)):
            raise TypeError("lookup_error must be a subclass of navbook.registry."
                            "UnknownNameError")
        self.what = str(what)
        self.lookup_error = lookup_error
        self._items: dict[str, tuple[str, T]] = {}  # key -> (name as registered, object)

    # ------------------------------------------------------------------ the rules
    @staticmethod
    def key(name: str) -> str:
        """The one case rule: ``name`` without surrounding white space, case-folded."""
        return str(name).strip().casefold()

    def register(self, name: str, obj: T, *, replace: bool = False) -> T:
        """Register ``obj`` under ``name`` and return ``obj``.

        Raises
        ------
        ValueError
            For an empty name.
        DuplicateNameError
            If another object holds the name and ``replace`` is false (the same object,
            or a re-definition of it, is not a duplicate).
        """
        if not isinstance(name, str) or not name.strip():
            raise ValueError(f"a {self.what} name must be a non-empty string, got {name!r}")
        k = self.key(name)
        old = self._items.get(k)
        if old is not None and not replace and not _same_definition(old[1], obj):
            raise DuplicateNameError(
                f"a {self.what} named {old[0]!r} exists ({_describe(old[1])}); pass "
                f"replace=True to replace it with {_describe(obj)}")
        shown = old[0] if old is not None and not replace else name.strip()
        self._items[k] = (shown, obj)
        return obj

    def unregister(self, name: str) -> T:
        """Remove ``name`` and return its object; :class:`UnknownNameError` if absent."""
        obj = self.get(name)
        del self._items[self.key(name)]
        return obj

    def get(self, name: str, default: Any = _MISSING) -> T:
        """The object registered under ``name`` (``default``, if given, when there is none).

        Raises
        ------
        UnknownNameError
            (or the registry's ``lookup_error``) naming ``name``, the closest known name
            and every known one; only without a ``default``.
        """
        got = self._items.get(self.key(name))
        if got is not None:
            return got[1]
        if default is not _MISSING:
            return default
        known = self.names()
        hint = ""
        if isinstance(name, str) and name.strip():
            import difflib

            by_key = {self.key(n): n for n in known}
            close = difflib.get_close_matches(self.key(name), list(by_key), n=1, cutoff=0.6)
            if close:
                hint = f" (did you mean {by_key[close[0]]!r}?)"
        text = name if isinstance(name, str) else repr(name)
        shown = repr(text if len(text) <= 60 else text[:57] + "...")  # a short excerpt
        raise self.lookup_error(
            f"unknown {self.what} {shown}{hint}; known: {', '.join(known) or 'none'}",
            name=str(name), known=known)

    # ------------------------------------------------------------------ views
    def names(self) -> list[str]:
        """The registered names (as registered), sorted case-insensitively."""
        return sorted((n for n, _ in self._items.values()), key=self.key)

    def as_dict(self) -> dict[str, T]:
        """A copy ``{name as registered: object}``."""
        return {n: obj for n, obj in self._items.values()}

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and self.key(name) in self._items

    def __getitem__(self, name: str) -> T:
        return self.get(name)

    def __setitem__(self, name: str, obj: T) -> None:
        """``registry[name] = obj`` is ``register(name, obj, replace=True)``."""
        self.register(name, obj, replace=True)

    def __delitem__(self, name: str) -> None:
        self.unregister(name)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}, names={self.names()!r})"


def _describe(obj: object) -> str:
    qual = getattr(obj, "__qualname__", None)
    mod = getattr(obj, "__module__", None)
    return f"{mod}.{qual}" if qual and mod else repr(obj)[:60]
