"""Shared JSON shapes: complex numbers as {"re", "im"} (SPEC section 2), the strict model every
input document derives from and the one string type of input documents."""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, Strict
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
