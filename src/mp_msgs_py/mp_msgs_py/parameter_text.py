"""How rcl reads the value of ``--ros-args -p name:=value``, for ``marco_polo -p`` to read alike.

rcl parses the text as a one-line YAML document (libyaml), then types each scalar by rules
of its own, not YAML's (``rcl_yaml_param_parser``'s ``get_value``): a quoted scalar, or one
tagged ``!!str``, is a string; otherwise a bool is one of ``y``, ``yes``, ``true``, ``on`` or
their negations in three casings; then an integer as C's ``strtoll`` reads the whole text in
base 0 (``0x1f`` hex, ``017`` octal); then a double as ``strtod`` reads it (``1e3``,
``2.5e-3``, ``inf``, ``nan``, ``0x1p-2``, and YAML's ``.inf`` and ``.nan``); a number out of
range for either (C's ``ERANGE``) is neither; anything else is a string. A flow sequence
``[a, b]`` is a list of such scalars. PyYAML alone (YAML 1.1) reads ``1e3`` and ``2e-3`` as
strings, ``017`` as 15 and ``y`` as a string: ``marco_polo -p sim.cmd_timeout=1e3`` was
refused where ``sim --ros-args -p cmd_timeout:=1e3`` is taken.
"""

from fractions import Fraction
import math
import re
import sys
from typing import Any

import yaml

_TRUE = {'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'}
_FALSE = {'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'}
_YAML_FLOATS = {'.nan', '.NaN', '.NAN', '.inf', '.Inf', '.INF', '+.inf', '+.Inf', '+.INF',
                '-.inf', '-.Inf', '-.INF'}
_STR_TAG = 'tag:yaml.org,2002:str'
_SPACE = r'[ \t\n\v\f\r]*'
_INT = re.compile(_SPACE + r'([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')
_DECIMAL = re.compile(_SPACE + r'[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?')
_HEX = re.compile(_SPACE + r'([+-]?)0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)'
                  r'([pP][+-]?[0-9]+)?')
_SPECIAL = re.compile(_SPACE + r'[+-]?(inf|infinity|nan(\([0-9a-zA-Z_]*\))?)', re.IGNORECASE)
_INT64 = (-2**63, 2**63 - 1)


def rcl_value(text: str) -> Any:
    """Return the value rcl gives ``-p name:=text``: bool, int, float, str or a list of them.

    Raises:
        ValueError: rcl refuses the text too: not one YAML scalar or non-empty flow sequence
            of scalars of one type, or no value at all (``''``, a comment).

    """
    try:
        events = list(yaml.parse(text))
    except yaml.YAMLError as exc:
        if '\t' in text and text.lstrip(' ')[:1] not in ('\t', '[', '{', '"', "'", ''):
            # PyYAML refuses a tab in a plain scalar, libyaml takes one after its start (and
            # strips it at the end, as any blank).
            return _scalar(yaml.ScalarEvent(None, None, (True, False), text.strip(' \t')))
        raise ValueError(f'{text!r} is not a YAML value: {exc}') from None
    body = [e for e in events if not isinstance(
        e, (yaml.StreamStartEvent, yaml.StreamEndEvent, yaml.DocumentStartEvent,
            yaml.DocumentEndEvent))]
    if len(body) > 2 and isinstance(body[0], yaml.SequenceStartEvent) and isinstance(
            body[-1], yaml.SequenceEndEvent) and all(_given(e) for e in body[1:-1]):
        values = [_scalar(e) for e in body[1:-1]]
        if len({type(v) for v in values}) > 1:
            raise ValueError(f'{text!r}: the items of a list parameter are of one type')
        return values
    if len(body) == 1 and _given(body[0]):
        return _scalar(body[0])
    raise ValueError(f'{text!r}: a parameter value is a scalar or a non-empty list of scalars')


def _given(event: yaml.Event) -> bool:
    """Return whether ``event`` is a scalar with a value (rcl refuses an empty plain one)."""
    return isinstance(event, yaml.ScalarEvent) and bool(event.value or event.style in ("'", '"'))


def _scalar(event: yaml.ScalarEvent) -> Any:
    value = event.value
    if event.tag == _STR_TAG or event.style in ("'", '"'):
        return value
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    number = strtoll(value)
    if number is not None:
        return number
    number = strtod(value.replace('.', '', 1) if value in _YAML_FLOATS else value)
    return value if number is None else number


def strtoll(text: str) -> Any:
    """Return C's ``strtoll(text, &end, 0)`` if it reads all of ``text`` in range, else None."""
    match = _INT.fullmatch(text)
    if match is None or not text:
        return None
    sign, digits = match.groups()
    base = 16 if digits[:2] in ('0x', '0X') else 8 if digits[0] == '0' else 10
    number = int(digits[2:] if base == 16 else digits, base) * (-1 if sign == '-' else 1)
    return number if _INT64[0] <= number <= _INT64[1] else None


def strtod(text: str) -> Any:
    """Return C's ``strtod(text, &end)`` if it reads all of ``text`` in range, else None.

    Out of range is glibc's ``ERANGE``: a finite number that overflows, or one that
    underflows (below the smallest normal double, zero or subnormal, and not exactly so).
    """
    if not text:
        return None
    if _SPECIAL.fullmatch(text):
        stripped = text.strip()
        return float('nan') if 'nan' in stripped.lower() else float(stripped)
    hex_match = _HEX.fullmatch(text)
    decimal = _DECIMAL.fullmatch(text)
    if hex_match is not None or decimal is not None:
        # An exponent beyond any double's (and its digits') is out of range, unless the
        # mantissa is zero: decided here, as exact arithmetic on it would take forever.
        mantissa, exponent = (hex_match.group(2), hex_match.group(3)) if hex_match else \
            decimal.groups()
        digits = sum(c != '.' for c in mantissa)
        power = abs(int(exponent[1:])) if exponent else 0
        if power > (1100 + 4 * digits if hex_match else 400 + digits):
            if any(c not in '0.' for c in mantissa):
                return None
            return -0.0 if text.strip().startswith('-') else 0.0
    if hex_match is not None:
        sign, mantissa, exponent = hex_match.groups()
        whole, _, fraction = mantissa.partition('.')
        exact = Fraction(int(whole + fraction or '0', 16), 16 ** len(fraction)) * \
            Fraction(2) ** int((exponent or 'p0')[1:]) * (-1 if sign == '-' else 1)
        try:
            number = float.fromhex(f'{sign}0x{mantissa}{exponent or "p0"}')
        except OverflowError:
            return None
    elif decimal is not None:
        exact = Fraction(text.strip())
        number = float(text.strip())  # (inf when it overflows)
    else:
        return None
    if math.isinf(number):
        return None
    if exact and abs(number) < sys.float_info.min and Fraction(number) != exact:
        return None
    return number
