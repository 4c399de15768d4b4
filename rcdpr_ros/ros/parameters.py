r"""Declarative ROS parameters: a table of specs -> declared, described, validated parameters.

A node lists its parameters once, as :class:`ParameterSpec` rows, and calls
:func:`declare_parameters`. That

* declares every parameter with a ``ParameterDescriptor`` (description, ``read_only``,
  ``FloatingPointRange`` / ``IntegerRange``, ``additional_constraints``), so ``ros2 param describe``
  documents it;
* installs an ``on_set_parameters`` callback (rclpy's public ``add_on_set_parameters_callback`` /
  ``add_post_set_parameters_callback``) that rejects an invalid update with
  ``SetParametersResult(successful=False, reason="parameter 'x' = 3.0 rejected: ...")`` naming the
  parameter and value (also for values given at start-up, which then raise
  ``InvalidParameterValueException``). The size is checked first: an array longer than
  :data:`MAX_ARRAY_LENGTH` or a string longer than :data:`MAX_STRING_LENGTH` is refused before any
  element is looked at, and a reason never repeats more than :data:`ECHO_CHARS` characters of a value;
* refuses, while a managed node is active (:meth:`DeclaredParameters.refuse_weakening_while`), the
  changes its specs mark as weakening safety (``weakens``: a longer timeout, a higher limit);
* keeps a typed, immutable snapshot of the current values (:attr:`DeclaredParameters.snapshot`),
  replaced atomically after each accepted update, and calls listeners with what changed.

The validation itself (:meth:`ParameterSpec.check`, :meth:`ParameterTable.check`) is plain Python and
is unit-tested without DDS.

Example
-------
>>> SPECS = [
...     ParameterSpec('rate_hz', 1000.0, 'Physics step rate (Hz).', range=(10.0, 10000.0), read_only=True),
...     ParameterSpec('mode', 'fast', 'Solver mode.', validator=lambda v: None if v in ('fast', 'exact')
...                   else "must be 'fast' or 'exact'"),
... ]
>>> table = ParameterTable(SPECS)
>>> table.check({'rate_hz': 5.0})
"parameter 'rate_hz' = 5.0 rejected: must be in [10, 10000]"

In a node: ``self.params = declare_parameters(self, SPECS)``, then ``self.params.snapshot.rate_hz``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)

from rcdpr_ros.core.errors import ConfigError

__all__ = ['ParameterSpec', 'ParameterTable', 'ParameterSnapshot', 'DeclaredParameters',
           'declare_parameters', 'one_of', 'frame_id_ok', 'TYPES', 'MAX_ARRAY_LENGTH', 'MAX_STRING_LENGTH',
           'ECHO_CHARS', 'larger_weakens', 'zero_or_larger_weakens']

#: Longest array value a parameter accepts (elements); longer ones are refused before being read.
MAX_ARRAY_LENGTH = 256
#: Longest string value (characters), e.g. a robot file path.
MAX_STRING_LENGTH = 4096
#: Most characters of a rejected value repeated in a reason.
ECHO_CHARS = 60

#: Parameter type names accepted by :class:`ParameterSpec` and their rcl_interfaces codes.
TYPES = {
    'bool': ParameterType.PARAMETER_BOOL,
    'integer': ParameterType.PARAMETER_INTEGER,
    'double': ParameterType.PARAMETER_DOUBLE,
    'string': ParameterType.PARAMETER_STRING,
    'bool_array': ParameterType.PARAMETER_BOOL_ARRAY,
    'integer_array': ParameterType.PARAMETER_INTEGER_ARRAY,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
}
_SCALAR = {'bool': bool, 'integer': int, 'double': float, 'string': str}

#: A validator returns ``None`` when the (type-checked) value is fine, else the reason it is not.
Validator = Callable[[Any], 'str | None']


def one_of(*allowed: Any) -> Validator:
    """Validator accepting scalars in ``allowed`` (or arrays whose every element is)."""
    def check(value: Any) -> str | None:
        values = value if isinstance(value, tuple) else (value,)
        bad = [v for v in values if v not in allowed]
        return None if not bad else f'{bad[0]!r} is not one of {list(allowed)}'
    return check


def frame_id_ok(value: Any) -> str | None:
    """Validator of a tf frame id: non-empty, no whitespace, no leading '/' (tf2 rejects those)."""
    if not value:
        return 'a frame id must not be empty'
    if any(c.isspace() for c in value) or value.startswith('/'):
        return f'{value!r} is not a valid frame id (no whitespace, no leading /)'
    return None


def _infer_type(default: Any) -> str:
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'integer'
    if isinstance(default, float):
        return 'double'
    if isinstance(default, str):
        return 'string'
    if isinstance(default, (list, tuple)) and default:
        return _infer_type(default[0]) + '_array'
    raise ConfigError(f'parameter default {default!r}: cannot infer the type; give type=')


def _fmt(v: Any) -> str:
    return f'{v:g}' if isinstance(v, float) else str(v)


def _echo(value: Any) -> str:
    """A short ``repr`` of a value for a reason: at most :data:`ECHO_CHARS` characters, never the bulk."""
    if isinstance(value, str):
        if len(value) > ECHO_CHARS:
            return repr(value[:ECHO_CHARS - 5]) + '...'
    elif hasattr(value, '__len__') and len(value) > 16:     # list, tuple, array.array: never repr the bulk
        return f'<{len(value)} elements>'
    text = repr(value)
    return text if len(text) <= ECHO_CHARS else text[:ECHO_CHARS - 3] + '...'


def _size_problem(value: Any) -> str | None:
    """Reason a value is too big to look at (checked before its elements), else ``None``."""
    if isinstance(value, (str, bytes)):
        if len(value) > MAX_STRING_LENGTH:
            return f'{len(value)} characters, more than the {MAX_STRING_LENGTH} allowed'
        return None
    try:
        n = len(value)
    except TypeError:
        return None
    if n > MAX_ARRAY_LENGTH:
        return f'{n} elements, more than the {MAX_ARRAY_LENGTH} allowed'
    return None


#: ``weakens(old, new) -> bool``: whether a run-time change makes the node less safe.
Weakens = Callable[[Any, Any], bool]


def larger_weakens(old: Any, new: Any) -> bool:
    """A larger value is less safe (a timeout, a speed or force limit, a tolerance)."""
    return new > old


def zero_or_larger_weakens(old: Any, new: Any) -> bool:
    """A limit where 0 means "off": switching it off or raising it is less safe."""
    return old > 0 and (new == 0 or new > old)


@dataclass(frozen=True)
class ParameterSpec:
    """One row of a node's parameter table.

    Attributes
    ----------
    name : str
        snake_case parameter name (dots allowed for groups; the snapshot attribute uses ``_``).
    default : Any
        Default value; its type is the parameter type unless ``type`` is given (needed for empty
        arrays). Integers are accepted for a ``double`` default.
    description : str
        Shown by ``ros2 param describe``; say the unit.
    type : str, optional
        One of :data:`TYPES`.
    range : (min, max), optional
        Inclusive bounds for ``integer`` / ``double`` parameters, or for each element of
        ``integer_array`` / ``double_array``. Published as ``IntegerRange`` / ``FloatingPointRange``
        for scalars.
    read_only : bool
        Set only at start-up (parameter file, ``-p`` override).
    validator : callable, optional
        ``validator(value) -> None | reason`` run after the type and range checks; ``value`` is the
        coerced Python value (arrays as tuples).
    constraints : str
        Extra text for ``ParameterDescriptor.additional_constraints`` (the range is added automatically).
    owned : bool
        With ``read_only``: written by the node itself (:meth:`DeclaredParameters.set_owned`), refused
        from anyone else (rclpy's descriptor is then not read-only, so the node can write it).
    weakens : callable, optional
        ``weakens(old, new) -> bool`` for a change that weakens safety; refused while a managed node is
        active (see :meth:`DeclaredParameters.refuse_weakening_while`).
    """

    name: str
    default: Any
    description: str
    type: str | None = None
    range: tuple | None = None
    read_only: bool = False
    validator: Validator | None = None
    constraints: str = ''
    owned: bool = False
    weakens: Weakens | None = None

    def __post_init__(self) -> None:
        ptype = self.type if self.type is not None else _infer_type(self.default)
        if ptype not in TYPES:
            raise ConfigError(f'parameter {self.name!r}: type {ptype!r} is not one of {sorted(TYPES)}')
        object.__setattr__(self, 'type', ptype)
        if self.range is not None:
            if ptype.split('_')[0] not in ('integer', 'double'):
                raise ConfigError(f'parameter {self.name!r}: a range needs a numeric type, not {ptype}')
            lo, hi = self.range
            if not lo <= hi:
                raise ConfigError(f'parameter {self.name!r}: range min {lo} > max {hi}')
        reason = self.check(self.default)
        if reason is not None:
            raise ConfigError(f'parameter {self.name!r}: default rejected: {reason}')

    # ----- values -----------------------------------------------------------------------------------
    @property
    def is_array(self) -> bool:
        """True for the ``*_array`` parameter types."""
        return self.type.endswith('_array')

    @property
    def element_type(self) -> str:
        """The type of one element (the type itself for a scalar parameter)."""
        return self.type[:-len('_array')] if self.is_array else self.type

    def coerce(self, value: Any) -> Any:
        """Value converted to the spec's Python type (int -> float for doubles, arrays -> tuple).

        Raises
        ------
        TypeError
            The value does not have this parameter's type (``bool`` is never an ``int``).
        """
        def one(v: Any) -> Any:
            et = self.element_type
            if et == 'double' and isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v)
            if et == 'integer' and isinstance(v, int) and not isinstance(v, bool):
                return int(v)
            if et in ('bool', 'string') and isinstance(v, _SCALAR[et]):
                return v
            # numpy scalars
            if hasattr(v, 'item') and not isinstance(v, (list, tuple, str)):
                return one(v.item())
            raise TypeError(f'expected {et}, got {type(v).__name__} {v!r}')
        if self.is_array:
            if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
                raise TypeError(f'expected {self.type}, got {type(value).__name__} {value!r}')
            return tuple(one(v) for v in value)
        return one(value)

    def check(self, value: Any) -> str | None:
        """``None`` if ``value`` is acceptable for this parameter, else the reason (without the name).

        The size comes first (:data:`MAX_ARRAY_LENGTH`, :data:`MAX_STRING_LENGTH`): a huge request
        costs one ``len``.
        """
        too_big = _size_problem(value)
        if too_big is not None:
            return too_big
        try:
            v = self.coerce(value)
        except TypeError as exc:
            return str(exc)
        values = v if self.is_array else (v,)
        if self.element_type == 'double':
            bad = [x for x in values if not math.isfinite(x)]
            if bad:
                return f'must be finite, got {bad[0]}'
        if self.range is not None:
            lo, hi = self.range
            bad = [x for x in values if not lo <= x <= hi]
            if bad:
                return f'must be in [{_fmt(lo)}, {_fmt(hi)}]' + (f', got element {_fmt(bad[0])}' if self.is_array
                                                                 else '')
        if self.validator is not None:
            return self.validator(v)
        return None

    def descriptor(self) -> ParameterDescriptor:
        """``ParameterDescriptor`` with description, type, read-only flag and range."""
        d = ParameterDescriptor(name=self.name, type=TYPES[self.type], description=self.description,
                                read_only=self.read_only and not self.owned)
        text = [self.constraints] if self.constraints else []
        if self.owned:
            text.append('read-only: set by the node')
        if self.weakens is not None:
            text.append('a change that weakens safety is refused while the node is active')
        if self.range is not None:
            lo, hi = self.range
            if self.type == 'double':
                d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
            elif self.type == 'integer':
                d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
            else:
                text.append(f'each element in [{_fmt(lo)}, {_fmt(hi)}]')
        d.additional_constraints = '; '.join(text)
        return d


class ParameterSnapshot(Mapping):
    """Immutable view of parameter values; attribute access (``snap.rate_hz``) and mapping access.

    Dots in parameter names become underscores for attribute access (``a.b`` -> ``snap.a_b``).
    """

    __slots__ = ('_values',)

    def __init__(self, values: Mapping[str, Any]):
        object.__setattr__(self, '_values', dict(values))

    def __getattr__(self, item: str) -> Any:
        values = object.__getattribute__(self, '_values')
        if item in values:
            return values[item]
        dotted = {k.replace('.', '_'): v for k, v in values.items()}
        if item in dotted:
            return dotted[item]
        raise AttributeError(f'no parameter {item!r}; parameters are {sorted(values)}')

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError('ParameterSnapshot is immutable')

    def __getitem__(self, key: str) -> Any:
        return self._values[key]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def replace(self, **changes: Any) -> 'ParameterSnapshot':
        """A new snapshot with ``changes`` applied over these values."""
        return ParameterSnapshot({**self._values, **changes})

    def __repr__(self) -> str:
        return 'ParameterSnapshot(' + ', '.join(f'{k}={v!r}' for k, v in self._values.items()) + ')'


CrossCheck = Callable[[ParameterSnapshot], 'str | None']


class ParameterTable:
    """The validated set of specs of one node (pure Python, no rclpy needed).

    Parameters
    ----------
    specs : iterable of ParameterSpec
    cross_check : callable, optional
        ``cross_check(snapshot) -> None | reason`` for rules between parameters (e.g.
        ``publish_rate_hz <= rate_hz``); run on the candidate values of every update after the
        per-parameter checks, and once after declaration.
    """

    def __init__(self, specs: Iterable[ParameterSpec], *, cross_check: CrossCheck | None = None):
        self.specs = {}
        for s in specs:
            if s.name in self.specs:
                raise ConfigError(f'parameter {s.name!r}: declared twice')
            self.specs[s.name] = s
        self.cross_check = cross_check

    def __contains__(self, name: str) -> bool:
        return name in self.specs

    def __iter__(self):
        return iter(self.specs.values())

    def defaults(self) -> ParameterSnapshot:
        """Snapshot of every parameter at its (coerced) default value."""
        return ParameterSnapshot({n: s.coerce(s.default) for n, s in self.specs.items()})

    def check(self, updates: Mapping[str, Any], current: Mapping[str, Any] | None = None, *,
              check_read_only: bool = False, run_cross_check: bool = True) -> str | None:
        """Reason the ``updates`` must be rejected, or ``None``; names outside the table are ignored.

        Parameters
        ----------
        updates : mapping name -> new value
        current : mapping, optional
            Current values (defaults when omitted), completed by ``updates`` for the cross check.
        check_read_only : bool
            Reject updates of read-only parameters (rclpy does this itself for declared ones).
        """
        for name, value in updates.items():
            spec = self.specs.get(name)
            if spec is None:
                continue
            if check_read_only and spec.read_only:
                return f'parameter {name!r} is read-only (set it at start-up)'
            reason = spec.check(value)
            if reason is not None:
                return f'parameter {name!r} = {_echo(value)} rejected: {reason}'
        if run_cross_check and self.cross_check is not None:
            base = dict(current if current is not None else self.defaults())
            base.update({n: self.specs[n].coerce(v) for n, v in updates.items() if n in self.specs})
            reason = self.cross_check(ParameterSnapshot(base))
            if reason is not None:
                changed = ', '.join(f'{n}={_echo(v)}' for n, v in updates.items() if n in self.specs)
                return f'parameters {changed} rejected: {reason}'
        return None

    def snapshot(self, values: Mapping[str, Any]) -> ParameterSnapshot:
        """Snapshot of ``values`` coerced to the spec types (missing names take their default)."""
        out = {}
        for n, s in self.specs.items():
            out[n] = s.coerce(values[n]) if n in values else s.coerce(s.default)
        return ParameterSnapshot(out)


Listener = Callable[[ParameterSnapshot, Mapping[str, Any]], None]


class DeclaredParameters:
    """A :class:`ParameterTable` declared on a node; see :func:`declare_parameters`.

    Attributes
    ----------
    snapshot : ParameterSnapshot
        Current values; replaced (never mutated) after each accepted update, so a callback that reads
        ``params.snapshot`` once sees consistent values.
    table : ParameterTable
    """

    def __init__(self, node: Any, table: ParameterTable):
        self.node = node
        self.table = table
        self._declaring = True
        self._writing_owned = False
        self._active: Callable[[], bool] | None = None
        self._listeners: list = []
        self.snapshot = table.defaults()
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def as_type(self, cls: type) -> Any:
        """The current values as an instance of a dataclass ``cls`` whose fields are the parameter
        names (dots replaced by underscores): a typed snapshot for type checkers and IDEs."""
        fields = {f.name for f in dataclasses.fields(cls)}
        values = {k.replace('.', '_'): v for k, v in self.snapshot.items()}
        missing = sorted(fields - set(values))
        if missing:
            raise ConfigError(f'{cls.__name__}: fields {missing} are not parameters of this table')
        return cls(**{k: v for k, v in values.items() if k in fields})

    def set_owned(self, name: str, value: Any) -> None:
        """Set a parameter that the node itself owns (spec ``owned``: read-only for everyone else).

        The value still goes through the validators. Raises :class:`ConfigError` when it is rejected.
        """
        from rclpy.parameter import Parameter
        spec = self.table.specs[name]
        if not spec.owned:
            raise ConfigError(f'parameter {name!r} is not owned by the node (spec owned=False)')
        v = spec.coerce(value)
        param = Parameter(name, Parameter.Type(TYPES[spec.type]), list(v) if spec.is_array else v)
        self._writing_owned = True
        try:
            result = self.node.set_parameters([param])[0]
        finally:
            self._writing_owned = False
        if not result.successful:
            raise ConfigError(result.reason)

    def refuse_weakening_while(self, active: Callable[[], bool]) -> None:
        """Refuse changes that weaken safety (specs with ``weakens``) while ``active()`` is true."""
        self._active = active

    def add_listener(self, listener: Listener) -> None:
        """Call ``listener(snapshot, changes)`` after every accepted update of this table's parameters.

        ``changes`` maps the changed names to their new (coerced) values. Listeners run inside the
        parameter service callback: keep them short (store the change and apply it on the next cycle).
        """
        self._listeners.append(listener)

    # ----- rclpy callbacks -------------------------------------------------------------------------
    def _weakening(self, updates: Mapping[str, Any]) -> str | None:
        if self._declaring or self._active is None or not self._active():
            return None
        for name, value in updates.items():
            spec = self.table.specs[name]
            if spec.weakens is not None and spec.weakens(self.snapshot[name], spec.coerce(value)):
                return (f'parameter {name!r} = {_echo(value)} rejected: it weakens safety (was '
                        f'{_echo(self.snapshot[name])}) and the node is active; deactivate it first '
                        f'(ros2 lifecycle set <node> deactivate)')
        return None

    def _on_set(self, parameters: Sequence[Any]) -> SetParametersResult:
        # (a NOT_SET value is a declaration by type, completed right after by the default)
        updates = {p.name: p.value for p in parameters if p.name in self.table and p.value is not None}
        if not updates:
            return SetParametersResult(successful=True)
        if not self._declaring and not self._writing_owned:
            owned = [n for n in updates if self.table.specs[n].owned]
            if owned:
                return SetParametersResult(successful=False, reason=f'parameter {owned[0]!r} is read-only: '
                                           'the node sets it (it is read back, not chosen)')
        reason = self.table.check(updates, self.snapshot, run_cross_check=not self._declaring)
        if reason is None:
            reason = self._weakening(updates)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: Sequence[Any]) -> None:
        changes = {p.name: self.table.specs[p.name].coerce(p.value) for p in parameters
                   if p.name in self.table and p.value is not None}
        if not changes:
            return
        self.snapshot = self.snapshot.replace(**changes)
        if self._declaring:
            return
        for listener in list(self._listeners):
            listener(self.snapshot, changes)


def _coerce_integer_overrides(node: Any, table: ParameterTable) -> None:
    """Let ``rate_hz: 1000`` (an integer in YAML) set a ``double`` parameter, as users expect.

    rclpy rejects an integer override of a double parameter with "Wrong parameter type"; convert such
    overrides before declaring. rclpy has no public accessor of the start-up overrides and runs no
    pre-set callback at declaration, so this reads its override table (``Node._parameter_overrides``,
    an attribute, not a method); harmless when it is absent.
    """
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        return
    from rclpy.parameter import Parameter
    for spec in table:
        p = overrides.get(spec.name)
        if p is None:
            continue
        if spec.type == 'double' and p.type_ == Parameter.Type.INTEGER:
            overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE, float(p.value))
        elif spec.type == 'double_array' and p.type_ == Parameter.Type.INTEGER_ARRAY:
            overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])


def declare_parameters(node: Any, specs: Iterable[ParameterSpec] | ParameterTable, *,
                       cross_check: CrossCheck | None = None) -> DeclaredParameters:
    """Declare a table of parameters on ``node`` with descriptors and validation.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : iterable of ParameterSpec, or a ParameterTable
    cross_check : callable, optional
        See :class:`ParameterTable` (ignored when ``specs`` is already a table).

    Returns
    -------
    DeclaredParameters
        ``.snapshot`` holds the values in force (defaults or start-up overrides).

    Raises
    ------
    rclpy.exceptions.InvalidParameterValueException
        A start-up override is rejected (the reason names the parameter and value).
    ConfigError
        The start-up values fail the cross check.

    Several tables may be declared on one node (e.g. ``robot`` first, then specs whose defaults
    depend on the robot); each validates only its own parameters.
    """
    from rclpy.parameter import Parameter
    table = specs if isinstance(specs, ParameterTable) else ParameterTable(specs, cross_check=cross_check)
    declared = DeclaredParameters(node, table)
    _coerce_integer_overrides(node, table)
    for spec in table:
        default = spec.coerce(spec.default)
        if spec.is_array and len(default) == 0:
            # rclpy cannot infer a type from an empty list: declare by type (not read-only yet), set the
            # empty default unless an override gave a value, then apply the spec's own descriptor.
            writable = dataclasses.replace(spec, read_only=False).descriptor()
            node.declare_parameter(spec.name, Parameter.Type(TYPES[spec.type]), writable)
            if node.get_parameter_or(spec.name).type_ == Parameter.Type.NOT_SET:
                result = node.set_parameters([Parameter(spec.name, Parameter.Type(TYPES[spec.type]), [])])[0]
                if not result.successful:  # pragma: no cover - an empty default passed spec.check
                    raise ConfigError(result.reason)
            if spec.read_only and not spec.owned:
                node.set_descriptor(spec.name, spec.descriptor())
        else:
            value = list(default) if spec.is_array else default
            node.declare_parameter(spec.name, value, spec.descriptor())
    declared._declaring = False
    values = {s.name: node.get_parameter(s.name).value for s in table}
    declared.snapshot = table.snapshot(values)
    if table.cross_check is not None:
        reason = table.cross_check(declared.snapshot)
        if reason is not None:
            raise ConfigError(f'{node.get_name()}: start-up parameters rejected: {reason}')
    return declared
