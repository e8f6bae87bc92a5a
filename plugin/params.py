# SPDX-License-Identifier: BSD-3-Clause
"""Parameter declarations: what a filter author writes, and the resolved spec derived from it."""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass
from typing import Any


class ParamError(ValueError):
    """A parameter value that does not fit its declaration."""


_FLOAT = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_INT = re.compile(r"[+-]?\d+")


def parse_float(text: str) -> float:
    """A plain decimal number; ValueError otherwise (Python's float also takes ``1_0``, ``٣``)."""
    text = text.strip()
    if not text.isascii() or not _FLOAT.fullmatch(text):
        raise ValueError(f"not a number: {text!r}")
    return float(text)


def parse_int(text: str) -> int:
    """A plain decimal integer; ValueError otherwise (Python's int also takes ``1_0``)."""
    text = text.strip()
    if not text.isascii() or not _INT.fullmatch(text):
        raise ValueError(f"not an integer: {text!r}")
    return int(text)


@dataclass(frozen=True)
class Length:
    """A length: absolute (model units) or a fraction of the layer's bounding-box diagonal.

    ``Length(0.1)`` is 0.1 model units; ``Length(0.02, relative=True)`` (written ``"2%"``) is
    2 % of the bbox diagonal of the layer the filter runs on, so one chain fits a 2 m model
    and a 0.2 m Kinect object.
    """

    value: float
    relative: bool = False

    def resolve(self, diagonal: float) -> float:
        """Absolute length for a layer whose bbox diagonal is ``diagonal``."""
        return self.value * diagonal if self.relative else self.value

    def __str__(self) -> str:
        if not self.relative:
            return repr(self.value)
        for digits in range(0, 18):  # the shortest percentage that parses back to the same fraction
            text = f"{self.value * 100:.{digits}f}"
            if float(text) / 100.0 == self.value:
                return text + "%"
        return f"{self.value * 100!r}%"

    @classmethod
    def parse(cls, text: str) -> "Length":
        """Parse ``"0.1"`` (absolute) or ``"2%"`` (relative to the bbox diagonal)."""
        text = text.strip()
        try:
            if text.endswith("%"):
                value, relative = parse_float(text[:-1]) / 100.0, True
            else:
                value, relative = parse_float(text), False
        except ValueError:
            raise ParamError(f"not a length: {text!r} (write e.g. 0.05 for model units or 2% of the bbox diagonal)") from None
        if not math.isfinite(value):
            raise ParamError(f"not a finite length: {text!r}")
        return cls(value, relative)


def rel(fraction: float) -> Length:
    """A length as a fraction of the bbox diagonal: ``rel(0.02)`` is ``"2%"``."""
    return Length(float(fraction), relative=True)


@dataclass(frozen=True)
class Param:
    """What a filter author writes inside ``Annotated[T, Param(...)]``."""

    doc: str
    range: tuple[float, float] | None = None
    unit: str = ""


_KINDS = {bool: bool, int: numbers.Integral, float: numbers.Real, str: str}
_TYPE_NAMES = {bool: "bool", int: "int", float: "float", str: "str", Length: "length"}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter, resolved from a filter's signature: the single source of truth."""

    name: str
    type: type  # bool | int | float | str | Length
    default: Any
    doc: str
    unit: str = ""
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] | None = None

    # --- Python values -------------------------------------------------------------------
    def validate(self, value: Any) -> Any:
        """Check a Python value; strings are parsed only for lengths ("2%"), never for bools."""
        if self.type is Length:
            return self._validate_length(value)
        if self.choices is not None:
            if not isinstance(value, str) or value not in self.choices:
                raise ParamError(f"'{self.name}' must be one of {list(self.choices)}: {value!r}")
            return value
        kind = _KINDS[self.type]
        if isinstance(value, bool) != (self.type is bool) or not isinstance(value, kind):
            raise ParamError(f"'{self.name}' must be {_TYPE_NAMES[self.type]}: {value!r}")
        value = self.type(value)
        if self.type is float and not math.isfinite(value):
            raise ParamError(f"'{self.name}' must be finite: {value!r}")
        self._check_range(value, value)
        return value

    def _validate_length(self, value: Any) -> Length:
        if isinstance(value, str):
            value = Length.parse(value)
        elif isinstance(value, numbers.Real) and not isinstance(value, bool):
            value = Length(float(value))
        elif not isinstance(value, Length):
            raise ParamError(f"'{self.name}' must be a length (0.05, or '2%' of the bbox diagonal): {value!r}")
        if not math.isfinite(value.value):
            raise ParamError(f"'{self.name}' must be finite: {value}")
        if value.relative:
            # a declared positive minimum (a voxel edge, a radius) rules out 0 % as well
            positive = self.range is not None and self.range[0] > 0
            if not (0.0 < value.value if positive else 0.0 <= value.value) or value.value > 1.0:
                raise ParamError(f"'{self.name}' must be in {'(0%' if positive else '[0%'}, 100%] of the "
                                 f"bbox diagonal: {value}")
        else:
            self._check_range(value.value, value)
        return value

    def _check_range(self, number: float, shown: Any) -> None:
        if self.range is not None and not self.range[0] <= number <= self.range[1]:
            raise ParamError(f"'{self.name}' must be in [{self.range[0]}, {self.range[1]}]: {shown}")

    # --- text (CLI, .mlx) ----------------------------------------------------------------
    def parse_text(self, text: str) -> Any:
        """Parse a command-line or .mlx string into a validated value."""
        if self.type is bool:
            if text not in ("true", "false"):
                raise ParamError(
                    f"'{self.name}' must be true or false in lower case, as MeshLab reads it "
                    f"(MeshLab reads {text!r} as {'true' if text != 'false' else 'false'}): {text!r}"
                )
            return text == "true"
        if self.type is int:
            try:
                number = parse_int(text)
            except ValueError:
                raise ParamError(f"'{self.name}' must be an integer: {text!r}") from None
            return self.validate(number)
        if self.type is float:
            try:
                number = parse_float(text)
            except ValueError:
                raise ParamError(f"'{self.name}' must be a number: {text!r}") from None
            return self.validate(number)
        return self.validate(text)

    def format_text(self, value: Any) -> str:
        """Inverse of :meth:`parse_text`: floats with ``repr`` so they round-trip exactly."""
        if self.type is bool:
            return "true" if value else "false"
        if self.type is float:
            return repr(float(value))
        return str(value)

    @property
    def mlx_type(self) -> str:
        if self.choices is not None:
            return "RichEnum"
        if self.type is bool:
            return "RichBool"
        if self.type is int:
            return "RichInt"
        if self.type is float:
            return "RichDynamicFloat" if self.range is not None else "RichFloat"
        return "RichString"

    def to_mlx(self, value: Any) -> dict[str, str]:
        """The attributes of this parameter's ``<Param>`` element."""
        attrs = {"name": self.name}
        if self.choices is not None:
            attrs.update(type="RichEnum", value=str(self.choices.index(value)),
                         enum_cardinality=str(len(self.choices)))
            attrs.update({f"enum_val{i}": label for i, label in enumerate(self.choices)})
            return attrs
        if self.type is Length:
            # absolute → RichFloat (MeshLab-native); relative → RichString "2%" (lossless)
            if value.relative:
                return {**attrs, "type": "RichString", "value": str(value)}
            return {**attrs, "type": "RichFloat", "value": repr(value.value)}
        attrs.update(type=self.mlx_type, value=self.format_text(value))
        if attrs["type"] == "RichDynamicFloat":
            attrs.update(min=repr(float(self.range[0])), max=repr(float(self.range[1])))
        return attrs

    def from_mlx(self, attrib: dict[str, str]) -> Any:
        """Parse a ``<Param>`` element's attributes; raise ParamError naming the problem."""
        kind = attrib.get("type", "")
        if "value" not in attrib:
            raise ParamError(f"'{self.name}' has no value attribute")
        text = attrib["value"]
        if self.choices is not None:
            if kind != "RichEnum":
                raise ParamError(f"'{self.name}' must be type=\"RichEnum\", not {kind!r}")
            if text in self.choices:
                return text
            try:
                index = parse_int(text)
            except ValueError:
                raise ParamError(f"'{self.name}' must be an index 0..{len(self.choices) - 1} "
                                 f"or one of {list(self.choices)}: {text!r}") from None
            if not 0 <= index < len(self.choices):
                raise ParamError(f"'{self.name}' index must be in 0..{len(self.choices) - 1}: {index}")
            return self.choices[index]
        accepted = {
            bool: ("RichBool",),
            int: ("RichInt",),
            float: ("RichFloat", "RichDynamicFloat", "RichAbsPerc"),
            str: ("RichString",),
            Length: ("RichFloat", "RichDynamicFloat", "RichAbsPerc", "RichString"),
        }[self.type]
        if kind not in accepted:
            raise ParamError(f"'{self.name}' must have type {' or '.join(accepted)}, not {kind!r}")
        if self.type is Length and kind != "RichString":
            try:
                number = parse_float(text)
            except ValueError:
                raise ParamError(f"'{self.name}' must be a number: {text!r}") from None
            return self.validate(number)
        return self.parse_text(text)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (catalogue, docs)."""
        default = str(self.default) if self.type is Length else self.default
        return {
            "name": self.name,
            "type": _TYPE_NAMES[self.type] if self.choices is None else "choice",
            "default": default,
            "range": list(self.range) if self.range else None,
            "choices": list(self.choices) if self.choices else None,
            "unit": self.unit,
            "doc": self.doc,
        }
