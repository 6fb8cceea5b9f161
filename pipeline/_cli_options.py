"""CLI parameters made from the option tables, so each option is declared once (dictionary.options).

``with_options(SCHEMA, ...)`` adds one typer option per table entry to a
command (choices as enums, so ``--help`` lists them and shell completion
offers them), checks every given value against its table before the
command runs (one line, exit 2, nothing read yet), and hands the command the
checked values as ``options`` (a dict keyed by option name).
"""

from __future__ import annotations

import enum
import functools
import inspect
from collections.abc import Callable
from typing import Annotated, Any

import typer

from dictionary.options import Option, OptionSchema

PANEL = "Options from the option table"


def _choices_enum(option: Option) -> type[enum.Enum]:
    choices = option.allowed() or ()
    made: type[enum.Enum] = enum.Enum(option.name.title().replace("_", ""),  # type: ignore[assignment,misc]
                                      {c: c for c in choices}, type=str)
    return made


def _parameter(option: Option, panel: str) -> inspect.Parameter:
    kind: Any = option.kind
    default: Any = option.default
    if option.allowed() is not None:
        kind = _choices_enum(option)
        default = None if default is None else kind(default)
    elif option.words:  # a number that also takes a word ("auto"): the table converts it
        kind, default = str, None if default is None else str(default)
    if option.nullable:
        kind = kind | None
    flags = [option.flag] if option.kind is not bool else [f"{option.flag}/--no-{option.flag[2:]}"]
    if option.short:
        flags.append(option.short)
    info = typer.Option(*flags, help=option.describe(), rich_help_panel=panel, show_default=default is not None)
    return inspect.Parameter(_name(option), inspect.Parameter.KEYWORD_ONLY, default=default,
                             annotation=Annotated[kind, info])


def _name(option: Option) -> str:
    return f"{option.name}_option"  # "lambda" is a keyword: every table name gets a suffix


def with_options(*schemas: OptionSchema, panel: str = PANEL, skip: tuple[str, ...] = ()) -> Callable:
    """Decorate a command that takes ``options: dict``; its table options become CLI options.

    skip : options the command declares itself (or does not take).
    """
    table = OptionSchema(tuple(o for schema in schemas for o in schema if o.name not in skip))

    def decorate(command: Callable) -> Callable:
        signature = inspect.signature(command, eval_str=True)  # the command's own annotations, evaluated
        own = [p for p in signature.parameters.values() if p.name != "options"]

        @functools.wraps(command)
        def run(**kwargs: Any) -> Any:
            given = {o.name: kwargs.pop(_name(o)) for o in table}
            return command(**kwargs, options=table.check(given))

        params = own + [_parameter(o, panel) for o in table]
        run.__signature__ = signature.replace(parameters=params)  # type: ignore[attr-defined]
        return run

    return decorate


def option_values(options: dict, schema: OptionSchema) -> dict:
    """The values of one table's options, keyed by the attributes they set (for a constructor)."""
    return schema.fields(options, [o.name for o in schema])
