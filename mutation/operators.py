"""Project mutation operators for numpy code, plugged into cosmic-ray's operator registry.

cosmic-ray's core operators change arithmetic, comparisons, booleans, numbers, loops and decorators.
Numerical code fails silently in two more ways that they do not model, so the driver adds:

* ``rcdpr/SwapAllAny``: ``np.all`` <-> ``np.any`` and ``.all()`` <-> ``.any()``. A validity check that
  uses the wrong one accepts partly bad input (or rejects partly good input), and tests that only ever
  feed all-bad or all-good arrays cannot tell.
* ``rcdpr/SwapMinMax``: ``minimum`` <-> ``maximum``, ``min`` <-> ``max``, ``argmin`` <-> ``argmax``,
  ``amin`` <-> ``amax``, as attributes (``np.minimum``, ``x.max()``) or builtins (``min(a, b)``). A clip
  or bound intersection that picks the wrong side is the classic wrong-but-finite answer.

Each operator is a :class:`cosmic_ray.operators.operator.Operator` with examples, so the driver can
check it before a run (``mutation/run.py --self-check``).
"""
from __future__ import annotations

import parso.python.tree as tree
from cosmic_ray.operators.operator import Example, Operator

PROVIDER = 'rcdpr'


def _swap_positions(node, table: dict):
    """Yield the position of a ``Name`` leaf whose value is in ``table`` and that is an attribute
    (``x.name``) or a called builtin (``name(...)``)."""
    if not isinstance(node, tree.Name) or node.value not in table:
        return
    parent = node.parent
    if parent is None:
        return
    if parent.type == 'trailer' and parent.children[0] == '.':
        yield node.start_pos, node.end_pos
        return
    if parent.type in ('power', 'atom_expr') and parent.children[0] is node and len(parent.children) > 1:
        nxt = parent.children[1]
        if nxt.type == 'trailer' and nxt.children[0] == '(':
            yield node.start_pos, node.end_pos


class _NameSwap(Operator):
    table: dict = {}

    def mutation_positions(self, node):
        yield from _swap_positions(node, self.table)

    def mutate(self, node, index):
        assert index == 0
        node.value = self.table[node.value]
        return node


class SwapAllAny(_NameSwap):
    """``all`` <-> ``any`` on attributes (``np.all``, ``mask.any()``) and called builtins."""

    table = {'all': 'any', 'any': 'all'}

    @classmethod
    def examples(cls):
        return (Example('ok = np.all(x > 0)', 'ok = np.any(x > 0)'),
                Example('bad = (lo > hi).any()', 'bad = (lo > hi).all()'),
                Example('f = all(v for v in x)', 'f = any(v for v in x)'))


class SwapMinMax(_NameSwap):
    """``minimum``/``maximum``, ``min``/``max``, ``argmin``/``argmax``, ``amin``/``amax`` swapped."""

    table = {'minimum': 'maximum', 'maximum': 'minimum', 'min': 'max', 'max': 'min',
             'argmin': 'argmax', 'argmax': 'argmin', 'amin': 'amax', 'amax': 'amin',
             'nanmin': 'nanmax', 'nanmax': 'nanmin'}

    @classmethod
    def examples(cls):
        return (Example('x = np.minimum(a, b)', 'x = np.maximum(a, b)'),
                Example('x = max(a, b)', 'x = min(a, b)'),
                Example('i = np.argmin(r)', 'i = np.argmax(r)'),
                Example('v = r.max(axis=0)', 'v = r.min(axis=0)'))


class Provider:
    """cosmic-ray operator provider (``rcdpr/<name>``)."""

    _operators = {'SwapAllAny': SwapAllAny, 'SwapMinMax': SwapMinMax}

    def __iter__(self):
        return iter(self._operators)

    def __getitem__(self, name):
        return self._operators[name]


def register() -> None:
    """Add the project operators to cosmic-ray's registry (in this process)."""
    import cosmic_ray.plugins
    cosmic_ray.plugins.OPERATOR_PROVIDERS[PROVIDER] = Provider()
