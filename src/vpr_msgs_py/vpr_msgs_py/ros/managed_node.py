"""`ManagedNode`: what every vpr node shares, as a managed (lifecycle) rclpy node.

- Parameters from one table (`vpr_msgs_py.parameters`, declared by `vpr_msgs_py.ros.parameters`): declared with descriptors at construction,
  unknown -p names refused; a change is validated in the on-set callback (refused with the reason:
  read only, read at configure while configured, or a bad value) and applied in the post-set callback,
  from the next frame on (`parameters_applied`).
- `autostart` (when the table has it): `node_main.run_node` configures and activates at start.
- cleanup and shutdown call `close()`, which releases what configure made.
- `warn(kind, text[, every_s])`: one warning per kind every `every_s` (WARN_EVERY_S) seconds.
- A lifecycle transition that is not valid from the current state is refused (`ChangeState` answers
  success false, one warning names the valid ones), whether the request names it by label or by id:
  rclpy refuses an invalid label but raises on an invalid id, which would end the node.
- An integer for a float parameter is taken at run time as at start (`timeout:=1`): rclpy's own type
  check would refuse `set_parameters timeout=1` with "Wrong parameter type".
Timers run on the steady clock (`self.steady`), so they tick with use_sim_time and no /clock.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Mapping, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter

from rcl_interfaces.msg import SetParametersResult

from vpr_msgs_py.parameters import Param, ParameterError, by_name, check, refusal
from vpr_msgs_py.ros.parameters import declare_table

WARN_EVERY_S = 10.0


class ManagedNode(LifecycleNode):
    def __init__(self, name: str, table: Callable[[dict[str, Any]], Sequence[Param]],
                 renamed: Mapping[str, str] | None = None, **kwargs: Any) -> None:
        """`table(overrides)` gives the node's parameter table from the -p overrides (a technique node's
        table depends on its `technique`); `renamed` maps names the node no longer has to what to use."""
        super().__init__(name, **kwargs)
        overrides = {k: p.value for k, p in getattr(self, "_parameter_overrides", {}).items()}
        self.table = by_name(table(overrides))
        self.values = declare_table(self, tuple(self.table.values()), renamed)
        self.check_values(self.values)
        self.autostart = bool(self.values.get("autostart", False))
        self.start_failure = ""
        self.configured = False
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_warning: dict[str, float] = {}
        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

    # --- hooks for the node classes ---------------------------------------------------------------
    def check_values(self, values: dict[str, Any]) -> None:
        """Raise ValueError when the values do not fit together (each one alone was checked)."""

    def parameters_applied(self) -> None:
        """Called after accepted parameter changes were written to `self.values`."""

    def close(self) -> None:
        """Release what configure made (also at process exit)."""

    # --- shared behaviour ---------------------------------------------------------------------------
    def fail_start(self, error: BaseException | str) -> TransitionCallbackReturn:
        """Log why configure failed (one FATAL line) and refuse the transition."""
        self.start_failure = str(error)
        self.get_logger().fatal(self.start_failure)
        return TransitionCallbackReturn.FAILURE

    def release(self, *names: str) -> None:
        """Destroy the publishers, subscriptions and timers held in these attributes, and clear them."""
        for name in names:
            entity = getattr(self, name, None)
            if entity is None:
                continue
            kind = type(entity).__name__
            destroy = {"Timer": self.destroy_timer, "Subscription": self.destroy_subscription,
                       "Service": self.destroy_service}.get(kind, self.destroy_publisher)
            destroy(entity)
            setattr(self, name, None)

    def warn(self, kind: str, text: str, every_s: float = WARN_EVERY_S) -> None:
        now = time.monotonic()
        if now - self._last_warning.get(kind, -1e9) >= every_s:
            self._last_warning[kind] = now
            self.get_logger().warning(f"{text} (this warning repeats at most every {every_s:.0f} s)")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def _LifecycleNodeMixin__change_state(self, transition_id: int) -> TransitionCallbackReturn:  # noqa: N802
        """rclpy's transition step (every ChangeState request and trigger_* goes through it), after a
        check that `transition_id` is valid from the current state."""
        valid = {t[0]: t[1] for t in self._state_machine.available_transitions}
        if transition_id not in valid:
            _, state = self._state_machine.current_state
            choices = ", ".join(f"{label} ({i})" for i, label in sorted(valid.items())) or "none"
            self.get_logger().warning(f"refusing lifecycle transition id {transition_id}: not valid in state "
                                      f"{state!r} (valid there: {choices})")
            return TransitionCallbackReturn.FAILURE
        return LifecycleNode._LifecycleNodeMixin__change_state(self, transition_id)  # type: ignore[attr-defined]

    def _coerce_parameters(self, params: list[Parameter]) -> list[Parameter]:
        """Integers given for float parameters (and integer lists for lists of numbers) become floats before
        rclpy checks their type."""
        coerced = []
        for p in params:
            param = self.table.get(p.name)
            if (param is not None and param.kind == "float" and p.type_ == Parameter.Type.INTEGER):
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif param is not None and param.kind == "float_list" and p.type_ == Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            coerced.append(p)
        return coerced

    def _validate_parameters(self, params: list) -> SetParametersResult:
        values = dict(self.values)
        for p in params:
            param = self.table.get(p.name)
            if param is None:
                continue  # use_sim_time and the other standard parameters
            reason = refusal(param, self.configured)
            if reason is None:
                try:
                    values[p.name] = check(param, p.value)
                except ParameterError as error:
                    reason = str(error)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        try:
            self.check_values(values)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list) -> None:
        for p in params:
            if p.name in self.table:
                self.values[p.name] = check(self.table[p.name], p.value)
        self.parameters_applied()
