"""Shared JSON shapes: complex numbers as {"re", "im"} (SPEC section 2), the strict model every
input document derives from and the one string type of input documents."""

from __future__ import annotations

import numbers
import re
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, Strict
from pydantic_core import PydanticCustomError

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
