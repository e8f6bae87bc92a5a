# SPDX-License-Identifier: BSD-3-Clause
import pytest

from symfilter.plugin import Length, ParamError, rel
from symfilter.plugin.params import ParamSpec

FLOAT = ParamSpec("score", float, 2.0, "doc", range=(0.0, 10.0))
BOOL = ParamSpec("flag", bool, True, "doc")
LENGTH = ParamSpec("size", Length, Length(0.1), "doc", range=(1e-9, 1e9))
CHOICE = ParamSpec("method", str, "a", "doc", choices=("a", "b"))


def test_validation_never_coerces_strings_to_bool():
    with pytest.raises(ParamError, match="'flag' must be bool"):
        BOOL.validate("false")
    assert BOOL.validate(False) is False


def test_range_errors_name_parameter_bounds_and_value():
    with pytest.raises(ParamError, match=r"'score' must be in \[0.0, 10.0\]: 11.0"):
        FLOAT.validate(11.0)
    with pytest.raises(ParamError, match="must be float"):
        FLOAT.validate(True)
    with pytest.raises(ParamError, match="finite"):
        FLOAT.validate(float("nan"))


def test_lengths_absolute_or_relative():
    assert LENGTH.validate(0.2) == Length(0.2)
    assert LENGTH.validate("2%") == rel(0.02)
    assert rel(0.02).resolve(3.0) == pytest.approx(0.06)
    assert Length(0.2).resolve(3.0) == 0.2
    with pytest.raises(ParamError, match="0%, 100%"):
        LENGTH.validate("150%")
    with pytest.raises(ParamError, match="not a length"):
        LENGTH.validate("big")


@pytest.mark.parametrize("spec, value", [(FLOAT, 0.1 + 0.2), (BOOL, False), (LENGTH, rel(0.07)),
                                         (LENGTH, Length(1 / 3)), (CHOICE, "b")])
def test_mlx_attributes_round_trip_exactly(spec, value):
    assert spec.from_mlx(spec.to_mlx(value)) == value


def test_mlx_bool_is_strict_where_meshlab_is_not():
    with pytest.raises(ParamError, match="lower case"):
        BOOL.from_mlx({"name": "flag", "type": "RichBool", "value": "False"})


def test_mlx_enum_by_index_or_label():
    assert CHOICE.from_mlx({"type": "RichEnum", "value": "1", "enum_cardinality": "2"}) == "b"
    assert CHOICE.from_mlx({"type": "RichEnum", "value": "b"}) == "b"
    with pytest.raises(ParamError, match="index"):
        CHOICE.from_mlx({"type": "RichEnum", "value": "5"})
