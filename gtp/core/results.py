"""The one representation of a task's result: a pydantic model that is also the Python result.

A task's runner returns its result model (``gtp/core/schemas/<task>.py``); the CLI prints
``to_dict()``, the REST route returns ``to_json()`` and documents the same model in OpenAPI, and
the Python API hands the very object to the user. Fields are declared with the Python types a
user wants (``complex``, numpy arrays: :mod:`gtp.core.schemas.common`) and serialise to the JSON
of SPEC section 6, so mypy, the JSON schema and the JSON all come from one class definition.

``plot()`` is drawn by :mod:`gtp.figures`, a layer above the core: the figures register a
function per result class in :data:`FIGURES` (``gtp.figures.plot.register``, called by the
Python API when it is imported), so the core imports no figure module.
"""

from __future__ import annotations

from collections.abc import Callable
from html import escape
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# Result class -> the function drawing its Figure (filled in by gtp.figures.plot.register).
FIGURES: dict[type[Result], Callable[[Any], Figure]] = {}


def _openapi_description(schema: dict[str, Any], cls: type[Any]) -> None:
    """A class marked ``docstring_for_python`` keeps its docstring out of OpenAPI: written for
    Python readers (``help()``, the API reference), it would change the wire contract's text."""
    if cls.__dict__.get("docstring_for_python"):
        schema.pop("description", None)


def short(value: Any) -> str:
    """A value in a repr: numbers to 5 significant digits, long arrays by their shape."""
    if isinstance(value, float):
        return f"{value:.5g}"
    if isinstance(value, complex):
        return f"{value.real:.5g}{value.imag:+.5g}j"
    if isinstance(value, np.ndarray):
        if value.size > 4 or value.ndim > 1:
            return f"array(shape={value.shape})"
        return "[" + ", ".join(short(complex(x) if np.iscomplexobj(x) else float(x))
                               for x in value) + "]"
    if isinstance(value, BaseModel):
        return f"{type(value).__name__}(...)"
    if isinstance(value, list | dict):
        return f"<{len(value)} {'items' if isinstance(value, list) else 'entries'}>"
    return repr(value)


class Result(BaseModel):
    """A task's result (or a part of one): attribute access, ``to_dict()``, a short repr, HTML
    and ``plot()``.

    ``exclude_none``: the command drops null keys (optional sections). ``title``: the name shown
    in reprs (the class keeps its OpenAPI component name, e.g. ``SpectrumResponse`` is shown as
    ``SpectrumResult``, the name :mod:`gtp` exports it under). ``docstring_for_python``: the
    class's docstring is for Python readers only (OpenAPI would show it as the description).
    """

    model_config = ConfigDict(json_schema_extra=_openapi_description)

    exclude_none: ClassVar[bool] = False
    title: ClassVar[str | None] = None
    docstring_for_python: ClassVar[bool] = False

    def to_dict(self) -> dict[str, Any]:
        """Exactly the JSON document of the matching ``gtp`` command (a plain dict)."""
        data: dict[str, Any] = self.model_dump(mode="json", exclude_none=self.exclude_none)
        return data

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text (what ``POST /v1/<task>`` answers)."""
        return self.model_dump_json(exclude_none=self.exclude_none)

    def plot(self) -> Figure:
        """A matplotlib Figure of the result (needs matplotlib: the ``plots`` extra)."""
        draw = next((f for cls, f in FIGURES.items() if isinstance(self, cls)), None)
        if draw is None:
            raise TypeError(f"{self._name()} has no figure; plot the whole result")
        figure: Figure = draw(self)
        return figure

    if not TYPE_CHECKING:  # hidden from mypy, which must see only the declared attributes

        def __getattr__(self, name: str) -> Any:
            """Only a better message for a misspelt attribute: it lists the fields."""
            try:
                return super().__getattr__(name)  # pydantic's (private attributes)
            except AttributeError:
                fields = ", ".join(type(self).model_fields)
                raise AttributeError(f"{self._name()} has no attribute {name!r}; it has "
                                     f"{fields}") from None

    def __eq__(self, other: object) -> bool:
        # numpy fields: compare the documents (pydantic's field-by-field == is ambiguous)
        return isinstance(other, type(self)) and type(other) is type(self) and \
            self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    @classmethod
    def _name(cls) -> str:
        return cls.title or cls.__name__

    def _fields(self) -> dict[str, Any]:
        """What the repr shows: the scalar fields and short arrays."""
        out = {}
        for name in type(self).model_fields:
            value = getattr(self, name)
            if value is not None and not isinstance(value, list | dict | BaseModel):
                out[name] = value
        return out

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={short(v)}" for k, v in self._fields().items())
        return f"{self._name()}({inner})"

    def __str__(self) -> str:
        return repr(self)

    def _repr_html_(self) -> str:
        rows = "".join(f"<tr><th style='text-align:left'>{escape(k)}</th>"
                       f"<td>{escape(short(v))}</td></tr>" for k, v in self._fields().items())
        return f"<table><caption>{escape(self._name())}</caption>{rows}</table>"
