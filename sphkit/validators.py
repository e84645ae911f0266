"""Validators for the components' parameters, shared by every room.

Each factory returns an attrs validator, ``validator(instance, attribute,
value)``, that raises :class:`~sphkit.errors.ParameterError` naming the class,
the attribute, the value and what was expected::

    IdealGas.gamma = '1.4'; expected a number > 1.0

The type is checked before the range: booleans and strings are not numbers,
NaN and inf are refused where a finite number is meant, and a float is not
an integer (2.5 is refused, never truncated; so is 3.0, whose type is not
an integer's). A real number of another kind (a numpy scalar, a
:class:`~fractions.Fraction`, a :class:`~decimal.Decimal`, an int where a
float is meant) is converted: the field holds a plain ``float`` (``int`` for
an integer field), so the numpy and compiled paths never meet a Fraction.
A number too large for a float (``10**400``) or an integer too large for 64
bits is refused, its digits abbreviated in the message. The same checks are
available as functions for values that are not attrs fields
(:func:`check_number`, :func:`check_integer`, :func:`check_choice`), with
``where`` naming the value in the message.

>>> import attrs
>>> @attrs.define
... class Spring:
...     k: float = attrs.field(validator=positive)
>>> Spring("1")
Traceback (most recent call last):
...
sphkit.errors.ParameterError: Spring.k = '1'; expected a number > 0
"""
from __future__ import annotations

import decimal
import fractions
import math
import numbers
from typing import Callable, Iterable

import attrs
import numpy as np

from .errors import ParameterError, did_you_mean

__all__ = ["is_number", "is_integer", "show", "check_number", "check_integer", "check_choice",
           "number", "positive", "non_negative", "finite", "greater_than", "in_range",
           "integer", "one_of", "optional", "boolean", "to_float", "where"]


def where(instance, attribute) -> str:
    """``"Class.attribute"``, the name a message gives a field."""
    return f"{type(instance).__name__}.{attribute.name}"


def is_number(value) -> bool:
    """A real number: int, float, Fraction, Decimal or a numpy scalar; not a bool, not a string."""
    return (isinstance(value, (numbers.Real, decimal.Decimal))
            and not isinstance(value, (bool, np.bool_)))


#: the most digits of an int that ``str`` gives (Python's int-to-str limit is 4300)
_STR_DIGITS = 4000


def _show_int(v: int) -> str:
    if v.bit_length() <= 128:
        return repr(v)
    sign, a = ("-" if v < 0 else ""), abs(v)
    if a.bit_length() > _STR_DIGITS * 3.32:
        return f"{sign}<an int of about {int(a.bit_length() * math.log10(2)) + 1} digits>"
    d = str(a)
    return f"{sign}{d[:6]}...{d[-4:]} ({len(d)} digits)"


def show(value) -> str:
    """``repr(value)`` for a message, a huge int's (or Fraction's) digits abbreviated.

    >>> show(10**400)
    '100000...0000 (401 digits)'
    """
    if isinstance(value, int) and not isinstance(value, bool):
        return _show_int(value)
    if isinstance(value, fractions.Fraction):
        return f"Fraction({_show_int(value.numerator)}, {_show_int(value.denominator)})"
    try:
        text = repr(value)
    except ValueError:  # an int subclass beyond the digit limit
        return f"<a {type(value).__name__}>"
    return text if len(text) <= 200 else f"{text[:60]}...{text[-20:]} ({len(text)} characters)"


def is_integer(value) -> bool:
    """An int or a numpy integer scalar; not a bool, not a float of integral value."""
    return (isinstance(value, (numbers.Integral, np.integer))
            and not isinstance(value, (bool, np.bool_)))


def _bounds_text(gt, ge, lt, le) -> str:
    lo = f"> {gt}" if gt is not None else (f">= {ge}" if ge is not None else "")
    hi = f"< {lt}" if lt is not None else (f"<= {le}" if le is not None else "")
    if lo and hi:  # "0 < value <= 1"
        return f"{lo.split()[1]} {'<' if gt is not None else '<='} value {hi}"
    return lo or hi


def _a(kind: str, text: str) -> str:
    """``"a number > 0"``, ``"an integer >= 1"``, ``"a number, dt > 0 or None ..."``."""
    article = "an" if kind[0] in "aeiou" else "a"
    if not text:
        return f"{article} {kind}"
    sep = " " if text[0] in "<>=0123456789-" else ", "
    return f"{article} {kind}{sep}{text}"


def check_number(name: str, value, *, gt=None, ge=None, lt=None, le=None,
                 finite: bool = True, expected: str | None = None) -> float:
    """Return ``value`` as a float, or raise :class:`ParameterError`.

    ``gt``/``ge``/``lt``/``le`` bound it; ``finite`` refuses NaN and inf
    (NaN is refused always); ``expected`` replaces the text that describes
    the range in the message (the type is still named: "a number, ...").
    """
    text = expected if expected is not None else _bounds_text(gt, ge, lt, le)
    if not is_number(value):
        raise ParameterError(f"{name} = {show(value)}; expected {_a('number', text)}")
    f = _as_float(value)
    if f is None:
        raise ParameterError(f"{name} = {show(value)}; expected {_a('number', text)} "
                             "that fits a float (|x| < 1.8e308)")
    if f != f or (finite and not math.isfinite(f)):
        raise ParameterError(f"{name} = {show(value)}; expected "
                             + (f"{text} (a finite number)" if text else "a finite number"))
    if ((gt is not None and not f > gt) or (ge is not None and not f >= ge)
            or (lt is not None and not f < lt) or (le is not None and not f <= le)):
        raise ParameterError(f"{name} = {show(value)}; expected {text}")
    return f


def _as_float(value) -> float | None:
    """``float(value)``; NaN for a signalling Decimal NaN; None where a finite value
    is too large for a float (an infinite value given as such stays inf)."""
    try:
        with np.errstate(over="ignore"):
            f = float(value)
    except OverflowError:
        return None
    except ValueError:  # Decimal('sNaN')
        return math.nan
    if math.isinf(f):
        given_inf = (value.is_infinite() if isinstance(value, decimal.Decimal)
                     else isinstance(value, (float, np.floating)) and not np.isfinite(value))
        if not given_inf:
            return None
    return f


def check_integer(name: str, value, *, min: int | None = None, max: int | None = None,
                  expected: str | None = None) -> int:
    """Return ``value`` as an int, or raise :class:`ParameterError` (2.5 and 3.0 included)."""
    text = expected
    if text is None:
        text = _bounds_text(None, min, None, max)
    if not is_integer(value) or (min is not None and value < min) \
            or (max is not None and value > max):
        raise ParameterError(f"{name} = {show(value)}; expected {_a('integer', text)}")
    n = int(value)
    if not _INT64_MIN <= n <= _INT64_MAX:
        raise ParameterError(f"{name} = {show(value)}; expected {_a('integer', text)} "
                             "that fits 64 bits")
    return n


_INT64_MIN, _INT64_MAX = -2**63, 2**63 - 1


def _or_list(choices) -> str:
    quoted = [repr(c) for c in choices]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]


def check_choice(name: str, value, choices: Iterable):
    """Return ``value`` if it is one of ``choices``; otherwise raise with a "did you mean"."""
    choices = tuple(choices)
    try:
        ok = value in choices
    except TypeError:  # unhashable, or a numpy array compared elementwise
        ok = False
    if not ok or (isinstance(value, (bool, np.bool_))
                  and not any(isinstance(c, (bool, np.bool_)) for c in choices)):
        hint = did_you_mean(value, [str(c) for c in choices]) if isinstance(value, str) else ""
        raise ParameterError(f"{name} = {show(value)}{hint}; expected {_or_list(choices)}")
    return value


# ----------------------------------------------------------------------------- attrs
def _store(instance, attribute, value, converted):
    """Keep the converted value (a float for a Fraction, an int for an np.int64).

    A validator cannot return a value, so it sets the attribute itself
    (``object.__setattr__``: frozen and slotted classes too). It runs in
    ``__init__`` (and so in :func:`attrs.evolve`). A later assignment to a
    mutable class's field is validated but stores what was assigned (attrs
    sets the value after its validators ran): a field meant to be assigned
    after construction needs ``converter=to_float()`` as well.
    """
    if type(value) is not type(converted):
        try:
            object.__setattr__(instance, attribute.name, converted)
        except AttributeError:  # not an attribute of ``instance`` (a bare call)
            pass


def number(*, gt=None, ge=None, lt=None, le=None, finite: bool = True,
           expected: str | None = None) -> Callable:
    """Validator: a real number within the given bounds (see :func:`check_number`)."""
    def check(instance, attribute, value):
        _store(instance, attribute, value,
               check_number(where(instance, attribute), value, gt=gt, ge=ge, lt=lt, le=le,
                            finite=finite, expected=expected))
    check.__doc__ = f"A number {_bounds_text(gt, ge, lt, le)}".rstrip() + "."
    return check


def greater_than(bound, *, finite: bool = True) -> Callable:
    """Validator: a number ``> bound`` (finite unless ``finite=False``)."""
    return number(gt=bound, finite=finite)


def in_range(lo, hi, *, lo_open: bool = False, hi_open: bool = False,
             expected: str | None = None) -> Callable:
    """Validator: a finite number in ``[lo, hi]`` (``lo_open``/``hi_open``: strict)."""
    return number(**{"gt" if lo_open else "ge": lo, "lt" if hi_open else "le": hi},
                  expected=expected)


def integer(*, min: int | None = None, max: int | None = None,
            expected: str | None = None) -> Callable:
    """Validator: an int (not a bool, not a float) within ``[min, max]``."""
    def check(instance, attribute, value):
        _store(instance, attribute, value,
               check_integer(where(instance, attribute), value, min=min, max=max,
                             expected=expected))
    return check


def one_of(choices: Iterable) -> Callable:
    """Validator: one of ``choices``; an unknown name gets the nearest as a suggestion."""
    choices = tuple(choices)

    def check(instance, attribute, value):
        check_choice(where(instance, attribute), value, choices)
    return check


def boolean(instance, attribute, value):
    """Validator: True or False (a numpy bool too); not 0, 1 or a string."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{where(instance, attribute)} = {show(value)}; "
                             "expected True or False")


def to_float(*, finite: bool = True):
    """Converter: a number as a float, or a ParameterError naming ``Class.field``.

    For fields stored as floats whatever number was given (a cache key, say),
    where ``converter=float`` would take ``"1.2"`` or ``True`` and raise a
    raw ValueError on ``"abc"``.
    """
    def convert(value, self_, field):
        return check_number(f"{type(self_).__name__}.{field.name}", value, finite=finite)
    return attrs.Converter(convert, takes_self=True, takes_field=True)


def optional(validator: Callable) -> Callable:
    """Validator: ``None``, or what ``validator`` accepts."""
    def check(instance, attribute, value):
        if value is not None:
            validator(instance, attribute, value)
    return check


#: a finite number > 0
positive = number(gt=0)
#: a finite number >= 0
non_negative = number(ge=0)
#: a finite number
finite = number()
