"""Shared JSON shapes: complex numbers as {"re", "im"} (SPEC section 2)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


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
