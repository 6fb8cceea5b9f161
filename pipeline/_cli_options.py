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
import typing
from collections.abc import Callable, Iterable
from pathlib import PurePath
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from dictionary import InputError
from dictionary.options import Option, OptionSchema

PANEL = "Method options"
CONTEXT = "_typer_context"


def choice_parser(names: Callable[[], Iterable[str]]) -> Callable[[str], str]:
    """A typer ``parser`` accepting one of ``names()``, read when a value is parsed or the command's
    help is shown (not at start-up: ``pipeline -h`` loads no registry).

    Parameters
    ----------
    names : callable () -> iterable of str
        The choices: a registry's names, the shipped samples.

    Returns
    -------
    callable (str) -> str
    """

    def parse(value: str) -> str:
        choices = list(names())
        if value not in choices:
            raise typer.BadParameter(f"{value!r} is not one of {', '.join(map(repr, choices))}.")
        return value

    parse.names = names  # type: ignore[attr-defined]  # for the help's metavar (Group)
    return parse


class Group(TyperGroup):
    """The CLI's groups: in every command below, a flag's help shows no ``<bool>`` type (it takes
    no value), a ``choice_parser`` option lists its choices as read when the help is shown, and
    help text is wrapped to the terminal, not where the source lines break."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        for command in [self, *self.commands.values()]:
            command.get_params = _plain_types(command.get_params)  # type: ignore[method-assign]
            command.format_help = _listing_choices(command)  # type: ignore[method-assign]
            command.help = _paragraphs(command.help)


def _listing_choices(command: Any) -> Callable:
    """The command's help, each ``choice_parser`` option's metavar its choices as registered now."""
    format_help = command.format_help

    def listed(ctx: Any, formatter: Any) -> None:
        for param in command.params:
            info = getattr(getattr(param, "type_descriptor", None), "parameter_info", None)
            names = getattr(getattr(info, "parser", None), "names", None)
            if names is not None:
                param.metavar = "[" + "|".join(names()) + "]"
        format_help(ctx, formatter)

    return listed


def _paragraphs(text: str | None) -> str | None:
    """Help text with each paragraph on one line (rich keeps single newlines as hard breaks)."""
    if not text:
        return text
    return "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(text).split("\n\n"))


def _plain_types(get_params: Callable) -> Callable:
    """A command's parameters, each flag (``--help``, ``--json``, completion's) shown without a
    type, and each repeatable one as its item's type (``<path>``, not ``<list[Path]>``): an
    argument's name already ends in ``...``, and an option is repeated."""

    def params(ctx: Any) -> list:
        found = get_params(ctx)
        for param in found:
            if getattr(param, "is_flag", False) and param.metavar is None:
                param.metavar = ""
            descriptor = getattr(param, "type_descriptor", None)
            if getattr(descriptor, "is_list", False) and not getattr(descriptor, "is_choice", True):
                param.display_type = _item_type(descriptor)
        return found

    return params


def _item_type(descriptor: Any) -> Callable:
    """How help shows a repeatable parameter's type: its items'."""
    (item,) = typing.get_args(descriptor.annotation) or (str,)
    label = "path" if isinstance(item, type) and issubclass(item, PurePath) else item.__name__
    return lambda ctx: f"<{label}>"


def _choices_enum(option: Option) -> type[enum.Enum]:
    choices = option.allowed() or ()
    name = option.name.title().replace("_", "")
    made: type[enum.Enum] = enum.Enum(name, {c: c for c in choices}, type=str)  # type: ignore[misc]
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
    info = typer.Option(
        *flags, help=option.describe(), rich_help_panel=panel, show_default=default is not None
    )
    return inspect.Parameter(
        _name(option),
        inspect.Parameter.KEYWORD_ONLY,
        default=default,
        annotation=Annotated[kind, info],
    )


def _name(option: Option) -> str:
    return f"{option.name}_option"  # "lambda" is a keyword: every table name gets a suffix


def with_options(
    *schemas: OptionSchema,
    panel: str = PANEL,
    skip: tuple[str, ...] = (),
    paper: dict | None = None,
) -> Callable:
    """Decorate a command that takes ``options: dict``; its table options become CLI options.

    Parameters
    ----------
    *schemas : OptionSchema
        The tables whose options the command takes.
    panel : str
        The help panel they are listed under.
    skip : tuple of str
        Options the command declares itself (or does not take).
    paper : dict, optional
        The values the command's own ``--paper`` flag sets (``dictionary.PAPER_RULES``); an option
        given on the command line that disagrees with them is refused.
    """
    table = OptionSchema(tuple(o for schema in schemas for o in schema if o.name not in skip))

    def decorate(command: Callable) -> Callable:
        # the command's own annotations, evaluated
        signature = inspect.signature(command, eval_str=True)
        own = [p for p in signature.parameters.values() if p.name != "options"]

        @functools.wraps(command)
        def run(**kwargs: Any) -> Any:
            context = kwargs.pop(CONTEXT)
            given = {o.name: kwargs.pop(_name(o)) for o in table}
            if paper is not None and kwargs.get("paper"):
                given |= _paper_values(table, given, paper, context)
            return command(**kwargs, options=table.check(given))

        # The context says which options were typed (click's parameter source), for --paper's
        # conflicts.
        context_parameter = inspect.Parameter(
            CONTEXT, inspect.Parameter.KEYWORD_ONLY, annotation=typer.Context
        )
        params = own + [_parameter(o, panel) for o in table] + [context_parameter]
        run.__signature__ = signature.replace(parameters=params)  # type: ignore[attr-defined]
        return run

    return decorate


def _paper_values(
    table: OptionSchema, given: dict[str, Any], paper: dict[str, Any], context: typer.Context
) -> dict[str, Any]:
    """The paper's values for ``--paper``, refusing an option the user typed that says otherwise."""
    for option in table:
        source = context.get_parameter_source(_name(option))
        if option.name not in paper or source is None or source.name == "DEFAULT":
            continue
        value = given[option.name]
        value = value.value if isinstance(value, enum.Enum) else value
        if value != paper[option.name]:
            raise InputError(
                f"--paper keeps {option.flag} {paper[option.name]}, not {value}",
                field=option.flag,
                hint=f"drop {option.flag} or --paper",
            )
    return dict(paper)


def option_values(options: dict[str, Any], schema: OptionSchema) -> dict[str, Any]:
    """The values of one table's options, keyed by the attributes they set (for a constructor)."""
    return schema.fields(options, [o.name for o in schema])
