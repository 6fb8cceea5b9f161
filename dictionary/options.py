"""Options declared once: type, default, choices, unit, range and help, checked the same way
everywhere.

The ingest and select options are tables of ``Option``; the CLI's
parameters (with their choices in ``--help``), batch configs and manifests,
and ``IngestOptions`` all read and check against those tables, so a bad
value is refused with one line naming the option before any file is read.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from dictionary._errors import InputError

__all__ = ["Option", "OptionSchema"]


@dataclass(frozen=True)
class Option:
    """One option.

    Attributes
    ----------
    name : str
        The key in config files and manifests; the CLI flag is ``--`` + name with ``_`` as ``-``.
    kind : type
        float, int, str or bool.
    default : object
    help : str
    attr : str, optional
        The constructor's parameter, where it differs from ``name`` (``max_gap`` -> ``max_gap_s``).
    choices : tuple of str, or a callable returning one, optional
        The allowed values (a callable is read when asked: a registry may grow).
    unit : str, optional
        Shown in ``--help``.
    minimum, maximum : float, optional
        The allowed range; ``above`` makes the minimum exclusive.
    nullable : bool
        None is allowed (no value given).
    words : tuple of str
        Words a number option also takes, e.g. "auto" for the scale.
    validate : callable, optional
        A last check of the converted value; raises ValueError with the problem.
    """

    name: str
    kind: type
    default: object
    help: str
    attr: str | None = None
    choices: tuple[str, ...] | Callable[[], tuple[str, ...]] | None = None
    unit: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    above: bool = False
    nullable: bool = False
    words: tuple[str, ...] = ()
    validate: Callable[[object], object] | None = None
    short: str | None = None

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def field(self) -> str:
        """The attribute of the options object it sets."""
        return self.attr or self.name

    @property
    def named(self) -> str:
        """How a message names it: the attribute in backticks (the CLI shows the flag typed
        instead)."""
        return f"`{self.field}`"

    def allowed(self) -> tuple[str, ...] | None:
        return self.choices() if callable(self.choices) else self.choices

    def range_text(self) -> str:
        """The allowed range in words, e.g. ">= 0 and <= 1" ("" when any number goes)."""
        low = "" if self.minimum is None else f"{'>' if self.above else '>='} {self.minimum:g}"
        high = "" if self.maximum is None else f"<= {self.maximum:g}"
        return " and ".join(p for p in (low, high) if p)

    def describe(self) -> str:
        """The help text with the unit and range (choices are listed by the CLI itself)."""
        extra = [text for text in (self.unit, self.range_text()) if text]
        # not [...]: rich reads that as markup
        return self.help + (f" ({'; '.join(extra)})" if extra else "")

    def check(self, value: object, *, where: str | None = None) -> object:
        """The value converted to the option's type, or InputError naming the option and what is
        allowed.

        where : the file (and line) it came from; the flag is named otherwise.
        """
        if value is None:
            if self.nullable:
                return None
            self._refuse(value, "a value is needed", where)
        if isinstance(value, str) and value.strip().lower() in self.words:
            return value.strip().lower()
        converted = self._convert(value, where)
        choices = self.allowed()
        if choices is not None and converted not in choices:
            self._refuse(value, f"must be one of {', '.join(choices)}", where)
        if isinstance(converted, float | int) and not isinstance(converted, bool):
            self._check_range(converted, where)
        if self.validate is not None:
            try:
                self.validate(converted)
            except ValueError as exc:  # the validator's message says it all
                if where is None:
                    raise InputError(str(exc), field=self.named) from None
                raise InputError(f"option {self.name!r}: {exc}", path=where) from None
        return converted

    def _convert(self, value: object, where: str | None) -> object:
        kind = self.kind
        # an Enum from the CLI
        if hasattr(value, "value") and not isinstance(value, str | int | float):
            value = value.value  # type: ignore[attr-defined]
        if kind is str:
            if not isinstance(value, str):
                self._refuse(value, "must be text", where)
            return value
        if kind is bool:
            if isinstance(value, bool):
                return value
            text = str(value).strip().lower()
            if text not in ("true", "false", "1", "0", "yes", "no"):
                self._refuse(value, "must be true or false", where)
            return text in ("true", "1", "yes")
        if isinstance(value, bool):
            self._refuse(value, f"must be {'a whole number' if kind is int else 'a number'}", where)
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            words = f" or {', '.join(self.words)}" if self.words else ""
            self._refuse(
                value, f"must be {'a whole number' if kind is int else 'a number'}{words}", where
            )
        if not math.isfinite(number):
            self._refuse(value, "must be finite", where)
        if kind is int:
            if not number.is_integer():
                self._refuse(value, "must be a whole number", where)
            return int(number)
        return number

    def _check_range(self, number: float, where: str | None) -> None:
        low_ok = self.minimum is None or (
            number > self.minimum if self.above else number >= self.minimum
        )
        high_ok = self.maximum is None or number <= self.maximum
        if not (low_ok and high_ok):
            self._refuse(number, f"must be {self.range_text()}", where)

    def _refuse(self, value: object, problem: str, where: str | None) -> None:
        shown = (
            repr(value)
            if not isinstance(value, str) or len(value) < 60
            else repr(value[:57] + "...")
        )
        if where is None:
            raise InputError(f"{problem}, not {shown}", field=self.named)
        raise InputError(f"option {self.name!r} {problem}, not {shown}", path=where)


@dataclass(frozen=True)
class OptionSchema:
    """A table of options: look-up by name or attribute, defaults, and a check of many values at
    once."""

    options: tuple[Option, ...]
    _by_name: dict[str, Option] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {o.name: o for o in self.options})

    def __iter__(self):
        return iter(self.options)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Option:
        return self._by_name[name]

    def __add__(self, other: OptionSchema) -> OptionSchema:
        return OptionSchema(self.options + other.options)

    @property
    def names(self) -> list[str]:
        return list(self._by_name)

    def default(self, name: str) -> Any:
        """The default of option ``name``: what the library's classes take as theirs, declared once
        here."""
        return self._by_name[name].default

    def key(self, name: str) -> str | None:
        """The option a config or manifest key means (a dash may stand for the underscore), or
        None."""
        key = name.strip().replace("-", "_")
        return key if key in self._by_name else None

    def check(self, values: Mapping[str, object], *, where: str | None = None) -> dict[str, Any]:
        """Every value checked and converted; an unknown key is refused, naming the known ones."""
        out = {}
        for name, value in values.items():
            key = self.key(name)
            if key is None:
                known = ", ".join(sorted(self._by_name))
                raise InputError(f"unknown option {name!r}", path=where, hint=f"known: {known}")
            out[key] = self[key].check(value, where=where)
        return out

    def fields(
        self, values: Mapping[str, object], names: Iterable[str] | None = None
    ) -> dict[str, Any]:
        """Checked values keyed by the attributes they set (``max_gap`` -> ``max_gap_s``)."""
        wanted = set(names) if names is not None else None
        return {
            self[k].field: v
            for k, v in values.items()
            if k in self and (wanted is None or k in wanted)
        }

    def check_fields(self, obj: object) -> None:
        """Check the attributes of an options object (a dataclass built from this table)."""
        for option in self.options:
            if hasattr(obj, option.field):
                option.check(getattr(obj, option.field))
