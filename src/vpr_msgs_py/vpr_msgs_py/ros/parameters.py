"""A node's parameter table (`vpr_msgs_py.parameters`) declared on an rclpy node: descriptors, -p names
the node does not have, values checked before rclpy sees them."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.parameter import Parameter

from vpr_msgs_py.parameters import LIST_KINDS, STANDARD_PARAMETERS, WHEN_TEXT, Param, ParameterError, by_name, check, renamed_refusal


def descriptor(param: Param) -> Any:
    """The rcl_interfaces ParameterDescriptor of a Param (type, description, range, read_only)."""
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


def unknown_overrides(node: Any, table: Sequence[Param]) -> list[str]:
    """Names given with -p or a params file for this node that it does not have."""
    known = set(by_name(table)) | set(STANDARD_PARAMETERS) | set(getattr(node, "_parameters", {}))
    given = getattr(node, "_parameter_overrides", {})
    return sorted(n for n in given if n not in known and not n.startswith("qos_overrides."))


def declare_table(node: Any, table: Sequence[Param], renamed: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Declare every parameter of `table` on an rclpy node; returns {name: value}. Raises
    ParameterError for an old name in `renamed` (saying what to use), an unknown -p name (listing the
    valid ones) or a value the table refuses."""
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
