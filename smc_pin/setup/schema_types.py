"""The building blocks of the configuration schema: the base of every section, the gain and
signal types and their checks (see :mod:`smc_pin.setup.schema`)."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
)

from smc_pin.registry import Registry

SignalText = str | float


#: Larger magnitudes are not gains anyone means (a typo, a unit mix-up): refused, not simulated.
GAIN_LIMIT = 1e6


def _gain_check(test: Any, words: str, bounded: bool = True) -> AfterValidator:
    def check(value: float | list[float]) -> float | list[float]:
        values = value if isinstance(value, list) else [value]
        if not values:
            raise ValueError("expected a number or a non-empty list of numbers")
        bad = [v for v in values if not test(v)]
        if bad:
            raise ValueError(f"every value must be {words}; {bad[0]} is not")
        huge = [v for v in values if bounded and abs(v) > GAIN_LIMIT]
        if huge:
            raise ValueError(f"{huge[0]:g} is beyond the sane range ±{GAIN_LIMIT:g}")
        return value

    return AfterValidator(check)


def _finite(v: float) -> bool:
    return v == v and abs(v) < float("inf")


#: A diagonal gain: a scalar for every joint or one value per joint.
Gain = Annotated[float | list[float], _gain_check(_finite, "finite")]
PositiveGain = Annotated[
    float | list[float], _gain_check(lambda v: _finite(v) and v > 0, "positive")
]
NonNegativeGain = Annotated[
    float | list[float], _gain_check(lambda v: _finite(v) and v >= 0, ">= 0")
]
NegativeGain = Annotated[
    float | list[float], _gain_check(lambda v: _finite(v) and v < 0, "negative")
]
NonPositiveGain = Annotated[
    float | list[float], _gain_check(lambda v: _finite(v) and v <= 0, "<= 0")
]


def _registered(registry: Registry[Any]) -> Any:
    """A name of ``registry``: checked against it, its names listed in the JSON schema (and so in
    the configuration reference)."""
    return Annotated[
        str,
        AfterValidator(registry.check),
        Field(json_schema_extra={"enum": list(registry.names())}),
    ]


def _renamed(old: str, new: str) -> BeforeValidator:
    def check(value: Any) -> Any:
        if value == old:
            raise ValueError(f"{old!r} is now called {new!r}")
        return value

    return BeforeValidator(check)


class _Section(BaseModel):
    model_config = ConfigDict(
        extra="forbid", populate_by_name=True, frozen=False, use_attribute_docstrings=True
    )


def _yaml_off(value: Any) -> Any:
    """YAML 1.1 reads an unquoted ``off`` as False."""
    return "off" if value is False else value
