"""marco_polo -p reads a value as rcl reads -p name:=value: against rcl itself and libc."""

import ctypes
import ctypes.util
import math
import sys

from hypothesis import given, HealthCheck, settings, strategies as st
import pytest

from mp_bringup.launcher import node_parameters
from mp_msgs_py.parameter_text import rcl_value, strtod, strtoll

# Texts whose reading by rcl differs from YAML 1.1's (PyYAML), or is easy to get wrong.
TEXTS = ['1e3', '2e-3', '-1.5E+2', '017', '08', '0x1f', '-0x1F', 'y', 'N', 'yes', 'On', 'TRUE',
         'tRue', 'off', '.inf', '-.INF', '+.Inf', '.nan', 'inf', 'nan', 'Infinity', '-nan',
         'nan(1)', '1e999', '1e-999', '4e-320', '0x1p-2', '0x1.8p1', '1.', '.5', '+5', '-0',
         "'5'", '"1e3"', '!!str 5', "'true'", 'abc', '[1, 2]', '[1.5, 2e3]', '[a, b]',
         '[true, n]', '9223372036854775807', '9223372036854775808', '-9223372036854775808',
         '-9223372036854775809', '1_000', '0b101', '0o17', ' 5', 'true ', 'null', '~', '0x',
         '1e', '--1', '1e3x', '5\t', 'a\tb', '1e99999999', '-1e-99999999',
         '0e99999999', '-0.0e-99999999', '0x1p99999999', '0x0p-99999999']
# Texts rcl refuses (the node does not start): rcl_value raises, and the launcher then takes
# the text as it is (a string, which a number parameter refuses).
REFUSED = ['\ttrue', '[1, 2.5]', '[true, 1]', "[1, '2']", '[1, a]', '[]', ' ', '#c', '---', '|',
           '>', '!!str']


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)) or hasattr(a, 'tolist'):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return type(a) is type(b) and a == b


@pytest.mark.ros
def test_every_text_reads_as_rcl_reads_it(ros_context):
    from rclpy.node import Node
    for text in TEXTS:
        node = Node('probe', context=ros_context, cli_args=['--ros-args', '-p', f'p:={text}'],
                    automatically_declare_parameters_from_overrides=True)
        try:
            rcl = node.get_parameter('p').value
        finally:
            node.destroy_node()
        assert _same(rcl, rcl_value(text)), (text, rcl, rcl_value(text))


@pytest.mark.ros
def test_what_rcl_refuses_is_refused(ros_context):
    from rclpy.node import Node
    for text in REFUSED:
        with pytest.raises(Exception):  # noqa: B017 (rcl's own error, whatever its type)
            Node('probe', context=ros_context, cli_args=['--ros-args', '-p', f'p:={text}'],
                 automatically_declare_parameters_from_overrides=True).get_parameter('p')
        with pytest.raises(ValueError):
            rcl_value(text)


_NUMERIC = st.text(st.sampled_from('0123456789+-.eExXpPabcdfinINFtyAN '), max_size=10)


@pytest.mark.ros
# One context for every example: a node is made and destroyed per text, nothing is kept.
@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_NUMERIC)
def test_any_number_like_text_reads_as_rcl_reads_it(ros_context, text):
    from rclpy.node import Node
    try:
        node = Node('probe', context=ros_context, cli_args=['--ros-args', '-p', f'p:={text}'],
                    automatically_declare_parameters_from_overrides=True)
    except Exception:  # noqa: BLE001 (rcl refuses the text: so must we)
        with pytest.raises(ValueError):
            rcl_value(text)
        return
    try:
        rcl = node.get_parameter('p').value
    finally:
        node.destroy_node()
    assert _same(rcl, rcl_value(text)), (text, rcl, rcl_value(text))


def _libc():
    if not sys.platform.startswith('linux'):
        return None
    name = ctypes.util.find_library('c')
    return ctypes.CDLL(name, use_errno=True) if name else None


LIBC = _libc()


def _c_strtod(text: str):
    data = text.encode()
    end = ctypes.c_char_p()
    LIBC.strtod.restype = ctypes.c_double
    LIBC.strtod.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p)]
    ctypes.set_errno(0)
    buf = ctypes.c_char_p(data)
    value = LIBC.strtod(buf, ctypes.byref(end))
    errno = ctypes.get_errno()
    consumed = ctypes.cast(end, ctypes.c_void_p).value - ctypes.cast(buf, ctypes.c_void_p).value
    return value if data and consumed == len(data) and errno == 0 else None


def _c_strtoll(text: str):
    data = text.encode()
    end = ctypes.c_char_p()
    LIBC.strtoll.restype = ctypes.c_longlong
    LIBC.strtoll.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p), ctypes.c_int]
    ctypes.set_errno(0)
    buf = ctypes.c_char_p(data)
    value = LIBC.strtoll(buf, ctypes.byref(end), 0)
    errno = ctypes.get_errno()
    consumed = ctypes.cast(end, ctypes.c_void_p).value - ctypes.cast(buf, ctypes.c_void_p).value
    return value if data and consumed == len(data) and errno == 0 else None


@pytest.mark.skipif(LIBC is None, reason='needs the C library (Linux)')
@settings(max_examples=1000)
@given(st.one_of(_NUMERIC, st.floats().map(repr), st.floats().map(float.hex),
                 st.integers(-2**70, 2**70).map(str), st.integers(-2**70, 2**70).map(hex)))
def test_strtod_and_strtoll_read_as_libc_does(text):
    assert _same(_c_strtod(text), strtod(text)), text
    assert _same(_c_strtoll(text), strtoll(text)), text


@pytest.mark.parametrize('assignment, expected', [
    ('sim.cmd_timeout=5e-1', {'sim': {'cmd_timeout': 0.5}}),
    ('tracker.arrival_settle=2e-3', {'tracker': {'arrival_settle': 0.002}}),
    ('tracker.k_confirm=0x3', {'tracker': {'k_confirm': 3}}),
    ('planner.replan_rate=.5', {'planner': {'replan_rate': 0.5}}),
])
def test_the_launcher_takes_what_the_nodes_take(assignment, expected):
    assert node_parameters([assignment]) == expected


def test_a_number_in_e_notation_is_judged_as_a_number():
    # Before, '1e3' was read as the string '1e3' ("must be float").
    from mp_msgs_py.config import ConfigError
    with pytest.raises(ConfigError, match=r'sim.cmd_timeout: 1000.0 is out of range'):
        node_parameters(['sim.cmd_timeout=1e3'])
