"""Shared JSON shapes: complex numbers as {"re", "im"} (SPEC section 2), numpy arrays as lists,
the strict model every input document derives from and the one string type of input documents.

The result models declare their fields with the Python types of SPEC section 8 (a ``complex``,
a numpy array) through the annotated types below: each validates from its JSON form or from the
Python value, serialises to the JSON of SPEC section 6 and gives the JSON schema that JSON had as
a plain ``list[float]`` or :class:`Complex`, so the OpenAPI document is the wire format's.
"""

from __future__ import annotations

import numbers
import re
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    GetCoreSchemaHandler,
    Strict,
)
from pydantic_core import PydanticCustomError, core_schema

# C0 controls but tab and newline, and lone surrogates (JSON's "\ud800" decodes to one): they
# make JUnit XML ill-formed, cannot be encoded as UTF-8 and show as nothing in a terminal.
CONTROL_CHARACTER = re.compile("[\x00-\x08\x0b-\x1f\ud800-\udfff]")


def _printable(text: str) -> str:
    found = CONTROL_CHARACTER.search(text)
    if found is not None:
        raise PydanticCustomError(
            "control_character",
            "contains the control character U+{code} at position {position}: only printable "
            "text, tab and newline are allowed",
            {"code": f"{ord(found.group()):04X}", "position": found.start()},
        )
    return text


# Every string field of an input document: a JSON string of printable text.
Text = Annotated[str, Strict(), AfterValidator(_printable)]


def integer(value: Any) -> Any:
    """An integer field takes JSON integers and, from Python callers, numpy integers; never a
    bool, a float or a string (Literal[2, 3] alone would take 2.0)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise PydanticCustomError("int_type", "Input should be a valid integer")
    return int(value)


# Input types (SPEC section 6): an integer is a JSON integer and a number a JSON number, never a
# string or a bool (for integers, never a float); NaN and infinity are refused by StrictModel.
Real = Annotated[float, Strict()]
Count = Annotated[int, BeforeValidator(integer)]


class Complex(BaseModel):
    re: float = Field(description="real part")
    im: float = Field(description="imaginary part")

    @classmethod
    def of(cls, z: complex) -> Complex:
        return cls(re=float(z.real), im=float(z.imag))


class StrictModel(BaseModel):
    """Unknown keys are rejected (a misspelt key must not be silently ignored); NaN and infinity
    are refused in every float."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def _complex(value: Any) -> complex:
    if isinstance(value, Complex):
        return complex(value.re, value.im)
    if isinstance(value, complex | float | int | np.number):
        return complex(value)
    raise ValueError("must be a complex number or {'re', 'im'}")


def _complex_array(value: Any) -> NDArray[np.complex128]:
    return np.array([_complex(z) for z in value], dtype=np.complex128)


@dataclass(frozen=True)
class _AsJson:
    """Python value <-> JSON: ``wire`` is the JSON type (its schema is the field's), ``read``
    makes the Python value from a validated ``wire`` value or from a Python value, ``write``
    the JSON value from the Python one (every dump: ``model_dump()`` too gives the JSON's
    lists and ``{"re", "im"}``, as before these fields had Python types)."""

    wire: Any
    read: Any
    write: Any

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler
                                     ) -> core_schema.CoreSchema:
        # A wrap validator around the wire schema: the JSON schema (and a field's title) is the
        # wire type's, a Python value is taken as it is, a JSON value goes through the wire type.
        return core_schema.no_info_wrap_validator_function(
            self._validate, handler.generate_schema(self.wire),
            serialization=core_schema.plain_serializer_function_ser_schema(
                self.write, return_schema=handler.generate_schema(self.wire)))

    def _validate(self, value: Any, wire: core_schema.ValidatorFunctionWrapHandler) -> Any:
        try:
            return self.read(value)
        except (TypeError, ValueError):  # not the Python type: its JSON form (e.g. {"re", "im"})
            return self.read(wire(value))


def _floats(ndim: int) -> Any:
    def read(value: Any) -> NDArray[np.float64]:
        array = np.asarray(value, dtype=np.float64)
        if array.ndim != ndim:
            raise ValueError(f"must be a {ndim}-dimensional array of numbers")
        return array
    return read


def _any_floats(value: Any) -> NDArray[np.float64]:
    return np.asarray(value, dtype=np.float64)


def _nan_as_none(value: NDArray[np.float64]) -> list[float | None]:
    return [None if np.isnan(x) else float(x) for x in value]


def _none_as_nan(value: Any) -> NDArray[np.float64]:
    array: NDArray[np.float64] = _floats(1)([np.nan if x is None else x for x in value])
    return array


def _none_as_nan_2d(value: Any) -> NDArray[np.float64]:
    array: NDArray[np.float64] = _floats(2)([[np.nan if x is None else x for x in row]
                                             for row in value])
    return array


def _nan_as_none_2d(value: NDArray[np.float64]) -> list[list[float | None]]:
    return [_nan_as_none(row) for row in value]


def _tolist(value: NDArray[Any]) -> Any:  # nested lists of Python numbers
    return value.tolist()


def _complex_json(z: complex) -> Complex:
    return Complex.of(z)


def _complex_array_json(z: NDArray[np.complex128]) -> list[Complex]:
    return [Complex.of(x) for x in z]


ComplexNumber = Annotated[complex, _AsJson(Complex, _complex, _complex_json)]
"""A Python ``complex``; JSON ``{"re", "im"}``."""
ComplexArray = Annotated[NDArray[np.complex128],
                         _AsJson(list[Complex], _complex_array, _complex_array_json)]
"""A 1-D complex numpy array; JSON a list of ``{"re", "im"}``."""
FloatArray = Annotated[NDArray[np.float64], _AsJson(list[float], _floats(1), _tolist)]
"""A 1-D float numpy array; JSON a list of numbers."""
FloatMatrix = Annotated[NDArray[np.float64], _AsJson(list[list[float]], _floats(2), _tolist)]
"""A 2-D float numpy array; JSON a list of rows."""
MaybeFloatArray = Annotated[NDArray[np.float64],
                            _AsJson(list[float | None], _none_as_nan, _nan_as_none)]
"""A 1-D float numpy array whose NaN entries are ``null`` in JSON (a value that does not exist)."""
FloatArrayND = Annotated[NDArray[np.float64], _AsJson(list[Any], _any_floats, _tolist)]
"""A float numpy array of any shape; JSON nested lists."""
MaybeFloatMatrix = Annotated[NDArray[np.float64],
                             _AsJson(list[list[float | None]], _none_as_nan_2d, _nan_as_none_2d)]
"""A 2-D float numpy array whose NaN entries are ``null`` in JSON."""
