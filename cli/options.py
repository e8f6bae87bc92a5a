# SPDX-License-Identifier: BSD-3-Clause
"""ParamSpec -> click.Option: the only click-aware code about parameters."""

from __future__ import annotations

import click

from symfilter.plugin.params import Length, ParamError, ParamSpec


class LengthType(click.ParamType):
    """A length on the command line: ``0.05`` (model units) or ``2%`` (of the bbox diagonal)."""

    name = "length"

    def __init__(self, spec: ParamSpec):
        self.spec = spec

    def convert(self, value, param, ctx):
        if isinstance(value, Length):
            return value
        try:
            return self.spec.validate(Length.parse(str(value)))
        except ParamError as error:
            self.fail(str(error), param, ctx)


def to_click(p: ParamSpec) -> click.Option:
    flag = "--" + p.name.replace("_", "-")
    help_text = p.doc + (f" [{p.unit}]" if p.unit else "")
    if p.type is bool:
        return click.Option([f"{flag}/--no-{flag[2:]}", p.name], default=p.default, help=help_text,
                            show_default=True)
    if p.choices:
        kind = click.Choice(p.choices)
    elif p.type is Length:
        kind = LengthType(p)
        help_text += " Give model units (0.05) or a percentage of the bbox diagonal (2%)."
    elif p.type is float:
        kind = click.FloatRange(*p.range) if p.range else float
    elif p.type is int:
        kind = click.IntRange(int(p.range[0]), int(p.range[1])) if p.range else int
    else:
        kind = str
    default = str(p.default) if p.type is Length else p.default
    return click.Option([flag, p.name], type=kind, default=default, help=help_text, show_default=True)
