"""Node parameters as one table per node: declaration, descriptors, validation, `--help` and the node
sections of docs/ros-interface.md all come from it.

A `Param` states a parameter's name, default (its type follows from it), description, range or
choices, an optional validator, and when a change takes effect:
- "run": applied from the next frame (validated in the on-set callback, applied after it);
- "configure": read when the node is configured; set it while the (managed) node is unconfigured,
  changes in the inactive or active state are refused with that reason;
- "start": read only, fixed for the life of the process.

The rclpy glue (`declare_table`, `unknown_overrides`, `descriptor`) imports rclpy when called.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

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
    lines = ["| parameter | default | accepts | takes effect | description |", "| --- | --- | --- | --- | --- |"]
    for p in table:
        lines.append(f"| `{p.name}` | `{p.default_text()}` | {p.accepts()} | {WHEN_TEXT[p.when]} | {p.description} |")
    return "\n".join(lines)


def refusal(param: Param, configured: bool) -> str | None:
    """Why a change of `param` must be refused now, or None."""
    if param.when == "start":
        return f"parameter {param.name} is read only: set it when starting the node"
    if param.when == "configure" and configured:
        return (f"parameter {param.name} is read at configure: deactivate and clean up the node "
                f"(lifecycle), set it, then configure again")
    return None


# --- rclpy glue -------------------------------------------------------------------------------------
def descriptor(param: Param) -> Any:
    """The rcl_interfaces ParameterDescriptor of a Param (type, description, range, read_only)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

    types = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
             "float": ParameterType.PARAMETER_DOUBLE, "str": ParameterType.PARAMETER_STRING,
             "str_list": ParameterType.PARAMETER_STRING_ARRAY, "int_list": ParameterType.PARAMETER_INTEGER_ARRAY,
             "float_list": ParameterType.PARAMETER_DOUBLE_ARRAY}
    d = ParameterDescriptor(name=param.name, type=types[param.kind], description=param.description,
                            additional_constraints=f"{param.accepts()}; {WHEN_TEXT[param.when]}",
                            read_only=param.when == "start")
    if param.kind == "int" and (param.minimum is not None or param.maximum is not None):
        d.integer_range = [IntegerRange(from_value=int(param.minimum if param.minimum is not None else -2**63),
                                        to_value=int(param.maximum if param.maximum is not None else 2**63 - 1),
                                        step=0)]
    if param.kind == "float" and (param.minimum is not None or param.maximum is not None):
        d.floating_point_range = [FloatingPointRange(from_value=float(param.minimum if param.minimum is not None else -1e308),
                                                     to_value=float(param.maximum if param.maximum is not None else 1e308),
                                                     step=0.0)]
    return d


def renamed_refusal(names: Iterable[str], renamed: Mapping[str, str]) -> str | None:
    """Why a parameter given under a name the node no longer has is refused (what to use), or None."""
    for name in names:
        if name in renamed:
            return f"parameter {name}: {renamed[name]}"
    return None


def unknown_overrides(node: Any, table: Sequence[Param]) -> list[str]:
    """Names given with -p or a params file for this node that it does not have."""
    known = set(by_name(table)) | set(STANDARD_PARAMETERS) | set(getattr(node, "_parameters", {}))
    given = getattr(node, "_parameter_overrides", {})
    return sorted(n for n in given if n not in known and not n.startswith("qos_overrides."))


def declare_table(node: Any, table: Sequence[Param], renamed: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Declare every parameter of `table` on an rclpy node; returns {name: value}. Raises
    ParameterError for an old name in `renamed` (saying what to use), an unknown -p name (listing the
    valid ones) or a value the table refuses."""
    from rclpy.parameter import Parameter

    refusal_text = renamed_refusal(getattr(node, "_parameter_overrides", {}), renamed or {})
    if refusal_text:
        raise ParameterError(refusal_text)
    unknown = unknown_overrides(node, table)
    if unknown:
        raise ParameterError(f"unknown parameter(s) {', '.join(unknown)} for node {node.get_name()}; "
                             f"valid: {', '.join(p.name for p in table)}")
    overrides = getattr(node, "_parameter_overrides", {})
    values = {}
    for param in table:
        given = overrides.get(param.name)
        empty_list = False
        if given is not None:  # check (and coerce, e.g. an integer for a float) before rclpy sees it
            value = check(param, given.value)
            overrides[param.name] = Parameter(param.name, value=value)
            empty_list = param.kind in LIST_KINDS and not value
        elif param.name in overrides and param.kind in LIST_KINDS:  # -p voters:=[] may parse as "not set"
            empty_list = True
        if empty_list:  # rclpy types an empty list as a byte array: declare without it, then set it typed
            del overrides[param.name]
        list_type = {"str_list": Parameter.Type.STRING_ARRAY, "int_list": Parameter.Type.INTEGER_ARRAY,
                     "float_list": Parameter.Type.DOUBLE_ARRAY}.get(param.kind)
        default = list(param.default) if list_type else param.default
        if list_type and not default:
            declared = node.declare_parameter(param.name, list_type, descriptor(param))
        else:
            declared = node.declare_parameter(param.name, default, descriptor(param))
        if empty_list and default:
            node.set_parameters([Parameter(param.name, list_type, [])])
            declared = node.get_parameter(param.name)
        values[param.name] = check(param, declared.value)
    return values
