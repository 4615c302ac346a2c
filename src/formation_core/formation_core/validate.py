"""Input checks shared by every package: one implementation of each rule.

Every check takes ``(name, value, ...)`` in that order, returns the value in the form the
caller uses (a float, an int, a float array) and raises ``ValueError`` with a message that
names the argument. Types are exact: a ``bool`` is not a number and neither is a string
(``'1.5'``), so ``positive('dt', True)`` is refused rather than read as 1.0. numpy scalars
(and 0-d numeric arrays) are numbers.
"""

import math
import numbers
import re

import numpy as np

#: A drone name: a letter, then letters, digits or underscores (it becomes the ``/<drone>/``
#: namespace of the drone's topics).
DRONE_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
_DRONE_RULE = 'drone names are a letter, then letters, digits or underscores'


def is_number(value):
    """Whether ``value`` is a real, finite number (not a bool, not a string).

    Parameters
    ----------
    value : object
        Anything.

    Returns
    -------
    bool
        True for a finite int, float or numpy number (or 0-d numeric array).
    """
    if isinstance(value, np.ndarray):
        if value.ndim != 0 or value.dtype.kind not in 'iuf':
            return False
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return False
    return math.isfinite(value)


def _real(name, value, accept, rule, unit):
    if not is_number(value) or not accept(value):
        raise ValueError(f'{name} must be {rule}{unit}, got {value!r}')
    return float(value)


def number(name, value, unit=''):
    """``value`` as a float; ``ValueError`` naming ``name`` unless it is a finite number.

    Parameters
    ----------
    name, value : str, object
        The argument's name (for the message) and its value.
    unit : str, optional
        Appended to the rule in the message (e.g. ``' (s)'``).
    """
    return _real(name, value, lambda v: True, 'a finite number', unit)


def positive(name, value, unit=''):
    """``value`` as a float; ``ValueError`` naming ``name`` unless ``0 < value < inf``.

    Parameters
    ----------
    name, value, unit
        As :func:`number`.
    """
    return _real(name, value, lambda v: v > 0.0, 'positive and finite', unit)


def non_negative(name, value, unit=''):
    """``value`` as a float; ``ValueError`` naming ``name`` unless ``0 <= value < inf``.

    Parameters
    ----------
    name, value, unit
        As :func:`number`.
    """
    return _real(name, value, lambda v: v >= 0.0, 'non-negative and finite', unit)


def in_range(name, value, low, high, unit=''):
    """``value`` as a float; ``ValueError`` naming ``name`` unless ``low <= value <= high``.

    Parameters
    ----------
    name, value, unit
        As :func:`number`.
    low, high : float
        The closed interval the value must lie in.
    """
    return _real(name, value, lambda v: low <= v <= high, f'in [{low}, {high}]', unit)


def integer(name, value, minimum=None):
    """``value`` as an int; ``ValueError`` naming ``name`` unless an integer >= ``minimum``.

    Parameters
    ----------
    name, value : str, object
        The argument's name (for the message); the value to check (an int or numpy
        integer, not a bool, not a float).
    minimum : int, optional
        The smallest value accepted.

    Returns
    -------
    int
    """
    good = isinstance(value, (numbers.Integral, np.integer)) \
        and not isinstance(value, (bool, np.bool_))
    if not good or (minimum is not None and value < minimum):
        rule = 'an integer' if minimum is None else f'an integer >= {minimum}'
        raise ValueError(f'{name} must be {rule}, got {value!r}')
    return int(value)


def finite_array(name, value, shape=None):
    """``value`` as a float array; ``ValueError`` naming ``name`` unless finite and of ``shape``.

    Parameters
    ----------
    name, value : str, array_like
        The argument's name (for the message); numbers (no bools, no strings).
    shape : tuple of (int or None), optional
        The shape required; ``None`` in a place accepts any length there.

    Returns
    -------
    numpy.ndarray
    """
    raw = np.asarray(value)
    if raw.dtype.kind not in 'iuf':
        raise ValueError(f'{name} must be numbers, got {value!r}')
    array = raw.astype(float)
    if shape is not None and (array.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(array.shape, shape))):
        wanted = '(' + ', '.join('n' if w is None else str(w) for w in shape) + ')'
        raise ValueError(f'{name} must have shape {wanted}, got shape {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {array.tolist()}')
    return array


def finite_vector(name, value, length):
    """``value`` as a float array of ``length`` finite numbers.

    Parameters
    ----------
    name, value : str, array_like
        The argument's name (for the message); the numbers.
    length : int
        How many there must be.

    Returns
    -------
    numpy.ndarray, shape (length,)
    """
    raw = np.asarray(value)
    if raw.shape != (length,):
        raise ValueError(f'{name} must have {length} numbers, got shape {raw.shape}')
    return finite_array(name, raw, (length,))


def points(name, value, n=None):
    """``value`` as a finite ``(n, 3)`` float array (positions, m).

    Parameters
    ----------
    name, value : str, array_like
        The argument's name (for the message); the points.
    n : int, optional
        How many points there must be (any number when omitted).

    Returns
    -------
    numpy.ndarray, shape (n, 3)
    """
    return finite_array(name, value, (n, 3))


def drone_name(name, value):
    """``value`` unless it is not a drone name (a letter, then letters, digits or ``_``).

    Parameters
    ----------
    name, value : str, object
        The argument's name (for the message); the candidate drone name.

    Returns
    -------
    str
    """
    if not isinstance(value, str) or not DRONE_NAME.match(value):
        raise ValueError(f'{name}: {value!r} is not a drone name ({_DRONE_RULE})')
    return value


def drone_names(name, values):
    """``values`` as a list unless it is empty, holds a bad drone name or a name twice.

    Parameters
    ----------
    name, values : str, iterable of str
        The argument's name (for the message); the drone names, in order.

    Returns
    -------
    list of str
    """
    values = list(values or ())
    if not values:
        raise ValueError(f'{name} needs at least one drone name')
    for value in values:
        drone_name(name, value)
    if len(set(values)) != len(values):
        raise ValueError(f'{name}: drone names must be unique, got {values}')
    return values
