"""The README's parameter tables, made from the nodes themselves.

Each node is created once in a private context and its declared parameters are read back
with their descriptors, as ``ros2 param describe`` shows them: so the tables cannot drift
from the code, where every default exists once (the stages' config dataclasses). Run
``python -m mp_bringup.parameter_table --write README.md`` after changing a parameter; the
test suite runs it with ``--check``.
"""

import argparse
from pathlib import Path
import sys
from typing import Optional

BEGIN = '<!-- parameter tables: made by python -m mp_bringup.parameter_table -->'
END = '<!-- end of the parameter tables -->'

NODES = [('sim', 'mp_sim.sim_node', 'SimNode', {}),
         ('tracker', 'mp_tracker.tracker_node', 'TrackerNode', {}),
         ('planner', 'mp_planner.planner_node', 'PlannerNode', {}),
         ('pursuit', 'mp_pursuit.pursuit_node', 'PursuitNode', {'namespace': 'pursuer_0'}),
         ('recorder', 'mp_bringup.recorder_node', 'RecorderNode', {})]
"""(node, module, class, constructor keywords) of every node, in the README's order."""

# rclpy's own parameters, the same on every node: not ours to document.
_RCLPY = {'use_sim_time', 'start_type_description_service'}


def _value(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f'`{value}`' if value else 'empty'
    return f'{value:g}' if isinstance(value, float) else str(value)


def _range(d) -> str:
    r = d.floating_point_range or d.integer_range
    if not r:
        return ''
    lo, hi = r[0].from_value, r[0].to_value
    fmt = (lambda x: f'{x:g}') if d.floating_point_range else str
    if abs(hi) >= 1e299 or abs(hi) >= 2**62:
        return f'>= {fmt(lo)}'
    return f'{fmt(lo)} to {fmt(hi)}'


def node_table(module: str, cls: str, kwargs: dict, tmp: Path) -> str:
    """Return the markdown table of one node's parameters."""
    import importlib

    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node_cls = getattr(importlib.import_module(module), cls)
        extra = {}
        if cls == 'RecorderNode':
            from rclpy.parameter import Parameter
            extra['parameter_overrides'] = [Parameter('output', value=str(tmp / 'bag'))]
        node = node_cls(context=ctx, **kwargs, **extra)
        try:
            rows = ['| parameter | default | range | read-only | meaning |',
                    '| --- | --- | --- | --- | --- |']
            names = [n for n in node._parameters if n not in _RCLPY]
            for name, d in zip(names, node.describe_parameters(names)):
                default = node.get_parameter(name).value
                if cls == 'RecorderNode' and name == 'output':
                    default = 'bag'
                rows.append(f'| `{name}` | {_value(default)} | {_range(d)} | '
                            f'{"yes" if d.read_only else ""} | {d.description} |')
            return '\n'.join(rows)
        finally:
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
    finally:
        ctx.try_shutdown()


def tables(tmp: Path) -> str:
    """Return the parameter tables of every node, between the README's markers."""
    parts = [BEGIN]
    for name, module, cls, kwargs in NODES:
        parts += [f'`{name}`:', '', node_table(module, cls, kwargs, tmp), '']
    return '\n'.join(parts + [END])


def main(argv: Optional[list[str]] = None) -> int:
    """Write or check the README's parameter tables."""
    import tempfile
    parser = argparse.ArgumentParser(prog='python -m mp_bringup.parameter_table',
                                     description=__doc__.split('\n')[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--write', type=Path, metavar='README', help='replace the tables')
    group.add_argument('--check', type=Path, metavar='README', help='exit 1 if they differ')
    args = parser.parse_args(argv)
    path = args.write or args.check
    text = path.read_text()
    if BEGIN not in text or END not in text:
        print(f'{path}: error: no parameter tables ({BEGIN!r} ... {END!r})', file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        made = tables(Path(tmp))
    head, rest = text.split(BEGIN, 1)
    new = head + made + rest.split(END, 1)[1]
    if args.check:
        if new != text:
            print(f'{path}: the parameter tables are out of date: run python -m '
                  f'mp_bringup.parameter_table --write {path}', file=sys.stderr)
            return 1
        return 0
    path.write_text(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())
