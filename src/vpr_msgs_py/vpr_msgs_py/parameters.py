"""Node parameters as one table per node: declaration, descriptors, validation, `--help` and the node
sections of docs/ros-interface.md all come from it.

A `Param` states a parameter's name, default (its type follows from it), description, range or
choices, an optional validator, whether it names a file or folder (`path`), and when a change takes
effect:
- "run": applied from the next frame (validated in the on-set callback, applied after it);
- "configure": read when the node is configured; set it while the (managed) node is unconfigured,
  changes in the inactive or active state are refused with that reason;
- "start": read only, fixed for the life of the process.

Declaring a table on an rclpy node: `vpr_msgs_py.ros.parameters`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

from vpr_msgs_py.markdown import pipe_table

WHEN = ("run", "configure", "start")
STANDARD_PARAMETERS = ("use_sim_time", "start_type_description_service")
WHEN_TEXT = {"run": "applied from the next frame", "configure": "read at configure",
             "start": "read only"}


class ParameterError(ValueError):
    """A parameter value the node cannot use; the message names the parameter and what it accepts."""


class Ints(tuple):
    """The default of a list-of-integers parameter (its kind kept when empty), e.g. Ints((224, 224)) or Ints()."""

    def __repr__(self) -> str:
        return repr(list(self))


class Floats(tuple):
    """The default of a list-of-numbers parameter (its kind kept when empty), e.g. Floats((0.5, 0.5))."""

    __repr__ = Ints.__repr__


LIST_KINDS = {"str_list": str, "int_list": int, "float_list": float}  # kind -> the type of its items


@dataclass(frozen=True)
class Param:
    name: str
    default: bool | int | float | str | tuple[str, ...] | Ints | Floats
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    when: str = "run"
    validate: Callable[[Any], None] | None = None  # raises ValueError with the reason
    path: bool = False  # names a file or folder: a graph config's relative value may be relative to its folder

    def __post_init__(self) -> None:
        if self.when not in WHEN:
            raise ValueError(f"parameter {self.name}: when must be one of {WHEN}, got {self.when!r}")

    @property
    def kind(self) -> str:
        """bool, int, float, str, str_list, int_list (an `Ints` default) or float_list (a `Floats` default)."""
        if isinstance(self.default, bool):
            return "bool"
        if isinstance(self.default, int):
            return "int"
        if isinstance(self.default, float):
            return "float"
        if isinstance(self.default, str):
            return "str"
        return "float_list" if isinstance(self.default, Floats) else "int_list" if isinstance(self.default, Ints) \
            else "str_list"

    def accepts(self) -> str:
        """What values the parameter accepts, in words."""
        parts = [{"bool": "true or false", "int": "an integer", "float": "a number", "str": "a string",
                  "str_list": "a list of strings, e.g. [a,b]", "int_list": "a list of integers, e.g. [224,224]",
                  "float_list": "a list of numbers, e.g. [0.5,0.5,0.5]"}[self.kind]]
        if self.choices:
            parts = ["one of " + ", ".join(self.choices)]
        if self.minimum is not None and self.maximum is not None:
            parts.append(f"in [{_num(self.minimum)}, {_num(self.maximum)}]")
        elif self.minimum is not None:
            parts.append(f">= {_num(self.minimum)}")
        elif self.maximum is not None:
            parts.append(f"<= {_num(self.maximum)}")
        return " ".join(parts)

    def default_text(self) -> str:
        if self.kind in LIST_KINDS:
            return "[" + ",".join(map(str, self.default)) + "]"  # type: ignore[arg-type]
        if self.kind == "bool":
            return "true" if self.default else "false"
        return repr(self.default) if self.kind == "str" else _num(self.default)  # type: ignore[arg-type]


def _num(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def check(param: Param, value: Any) -> Any:
    """The value normalised to the parameter's type (int -> float, also in a list of numbers; None -> [] for
    lists; empty strings dropped from a list of strings), or ParameterError naming the parameter, the value
    and what it accepts."""
    kind = param.kind
    if kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if kind in LIST_KINDS:
        try:
            value = [] if value is None else list(value)
        except TypeError:  # a single value
            raise ParameterError(f"parameter {param.name} must be {param.accepts()}, got {value!r}") from None
        if kind == "float_list":
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
        if not all(isinstance(v, LIST_KINDS[kind]) and not isinstance(v, bool) for v in value):
            raise ParameterError(f"parameter {param.name} must be {param.accepts()}, got {value!r}")
        value = [v for v in value if v] if kind == "str_list" else value
    ok = {"bool": isinstance(value, bool), "int": isinstance(value, int) and not isinstance(value, bool),
          "float": isinstance(value, float), "str": isinstance(value, str)}.get(kind, True)
    if not ok:
        raise ParameterError(f"parameter {param.name} must be {param.accepts()}, got {value!r}")
    if param.choices and value not in param.choices:
        raise ParameterError(f"parameter {param.name} must be one of {', '.join(param.choices)}, got {value!r}")
    if param.minimum is not None and value < param.minimum or param.maximum is not None and value > param.maximum:
        raise ParameterError(f"parameter {param.name} must be {param.accepts()}, got {_num(value)}")
    if param.validate is not None:
        try:
            param.validate(value)
        except ValueError as error:
            raise ParameterError(f"parameter {param.name}: {error}") from None
    return value


def by_name(table: Iterable[Param]) -> dict[str, Param]:
    return {p.name: p for p in table}


def help_text(table: Sequence[Param], title: str = "ROS parameters (set with --ros-args -p NAME:=VALUE)") -> str:
    """The parameter list for --help."""
    width = max(len(p.name) for p in table) + 2
    lines = [f"{title}:"]
    for p in table:
        lines.append(f"  {p.name:<{width}}{p.description} (default {p.default_text()}; {p.accepts()}; "
                     f"{WHEN_TEXT[p.when]})")
    return "\n".join(lines)


def markdown_table(table: Sequence[Param]) -> str:
    """The documented parameter table of a node (docs/ros-interface.md)."""
    return "\n".join(pipe_table(["parameter", "default", "accepts", "takes effect", "description"],
                                ([f"`{p.name}`", f"`{p.default_text()}`", p.accepts(), WHEN_TEXT[p.when], p.description]
                                 for p in table)))


def refusal(param: Param, configured: bool) -> str | None:
    """Why a change of `param` must be refused now, or None."""
    if param.when == "start":
        return f"parameter {param.name} is read only: set it when starting the node"
    if param.when == "configure" and configured:
        return (f"parameter {param.name} is read at configure: deactivate and clean up the node "
                f"(lifecycle), set it, then configure again")
    return None


def renamed_refusal(names: Iterable[str], renamed: Mapping[str, str]) -> str | None:
    """Why a parameter given under a name the node no longer has is refused (what to use), or None."""
    for name in names:
        if name in renamed:
            return f"parameter {name}: {renamed[name]}"
    return None
