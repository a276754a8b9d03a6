"""Configuration dataclasses that refuse misspelled attributes.

``sc.camera.distnce = 2.2`` on a plain dataclass adds a new attribute and leaves the run
unchanged. A class decorated with :func:`strict` (above ``@dataclass``) accepts assignment only
to its dataclass fields, to attributes with a setter (properties and other data descriptors) and
to private names (starting with ``_``); anything else raises :class:`AttributeError` naming the
class, the bad name, the closest field and every field::

    Camera has no field 'distnce' (did you mean 'distance'?); fields: distance, alpha_x, ...

``__init__``, ``dataclasses.replace``, ``copy.deepcopy`` and pickling are unaffected (the
dataclass ``__init__`` assigns fields; copying and unpickling restore ``__dict__`` directly).
Frozen dataclasses keep refusing every assignment; a misspelled name gets the message above.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import weakref
from typing import Any, TypeVar

__all__ = ["strict", "field_names", "is_strict", "suggestion", "uncopyable", "unknown_field"]

T = TypeVar("T", bound=type)

_ALLOWED: weakref.WeakKeyDictionary[type, frozenset[str]] = weakref.WeakKeyDictionary()


def field_names(cls: type) -> tuple[str, ...]:
    """The dataclass fields of ``cls`` in declaration order."""
    return tuple(f.name for f in dataclasses.fields(cls))


def _allowed(cls: type) -> frozenset[str]:
    """Fields of ``cls`` (a subclass may add some) and attributes with a setter in its MRO."""
    names = _ALLOWED.get(cls)
    if names is None:
        settable = {
            name
            for klass in cls.__mro__
            for name, attr in vars(klass).items()
            if hasattr(type(attr), "__set__") and not name.startswith("__")
        }
        names = frozenset(field_names(cls)) | frozenset(settable)
        _ALLOWED[cls] = names
    return names


def suggestion(cls: type, name: str) -> str:
    """`` (did you mean 'x'?); fields: a, b, ...`` for the unknown name ``name`` of ``cls``."""
    fields = field_names(cls)
    close = difflib.get_close_matches(name, fields, n=1)
    if not close:  # "Kp" vs "kp": difflib's ratio is case-sensitive
        lower = {f.lower(): f for f in fields}
        close = [lower[c] for c in difflib.get_close_matches(name.lower(), list(lower), n=1)]
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"{hint}; fields: {', '.join(fields)}"


def unknown_field(cls: type, name: str) -> AttributeError:
    """The error for assigning the unknown attribute ``name`` on an instance of ``cls``."""
    return AttributeError(f"{cls.__name__} has no field {name!r}{suggestion(cls, name)}", name=name)


def uncopyable(obj: Any, prefix: str = "") -> tuple[str, Any] | None:
    """The path and value of the first field of ``obj`` (a strict dataclass; nested ones and
    lists of them are searched) that ``copy.deepcopy`` refuses, e.g. a generator; or None."""
    for f in dataclasses.fields(obj):
        value, path = getattr(obj, f.name), f"{prefix}{f.name}"
        items = [(path, value)]
        if isinstance(value, (list, tuple)):
            items += [(f"{path}[{i}]", v) for i, v in enumerate(value)]
        for p, v in items:
            if is_strict(v):
                found = uncopyable(v, f"{p}.")
                if found:
                    return found
        try:
            copy.deepcopy(value)
        except Exception:
            return path, value
    return None


def is_strict(obj: Any) -> bool:
    """Whether ``obj`` (an instance or a class) is a strict configuration dataclass."""
    return getattr(obj, "__avservo_strict__", False) is True


def strict(cls: T) -> T:
    """Class decorator, applied above ``@dataclass``: assigning an attribute that is not a field
    (nor a settable descriptor, nor a private ``_name``) raises :class:`AttributeError`."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"@strict goes above @dataclass (on {cls.__name__})")
    inner = cls.__setattr__  # object's, or the frozen dataclass's refusal

    def __setattr__(self: Any, name: str, value: Any) -> None:
        if not name.startswith("_") and name not in _allowed(type(self)):
            raise unknown_field(type(self), name)
        inner(self, name, value)

    __setattr__.__qualname__ = f"{cls.__qualname__}.__setattr__"
    cls.__setattr__ = __setattr__  # type: ignore[method-assign]
    cls.__avservo_strict__ = True  # type: ignore[attr-defined]
    return cls
