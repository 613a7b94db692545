"""The words of a sweep figure's axes: a swept key's label, from the schema's field
``title`` (``limits.du_max`` -> Δu_max [N], ``auxiliary.kp`` -> k_p, ``controllers.<x>.H``
-> H), and its values as compact tick texts (141.7, never 141.666666667).

The user's own words win: ``labels`` maps a key to the text to draw (used as given, so
matplotlib's ``$...$`` works in it), and ``tick_format`` is a format spec for every number
(``".1f"``, ``".0f"``, ``"g"``). A key the schema does not know is drawn as it is.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from auvdp_cli.scenario.messages import field_at
from auvdp_cli.study.grid import Axis

#: significant digits of a tick at least (more when two values would read the same)
DIGITS = 4
_SUBSCRIPT = re.compile(r"(?<![\w$])([^\W\d_]+)_([^\W_]+)")  # Δu_max, k_p, R_Δ


def math_text(text: str) -> str:
    """``Δu_max [N]`` -> ``$Δu_{max}$ [N]``: the schema's ``symbol_subscript`` written as
    a subscript."""
    return _SUBSCRIPT.sub(lambda m: f"${m[1]}_{{{m[2]}}}$", text)


def key_label(
    key: str, labels: Mapping[str, str] | None = None, kinds_of: dict[str, str] | None = None
) -> str:
    """The label of one swept key.

    Parameters
    ----------
    key : str
        A dotted key, as swept.
    labels : mapping, optional
        key -> text; a key in it gets that text, as given.
    kinds_of : dict, optional
        Controller entry name -> kind, to find ``controllers.<entry>.<key>`` in the
        entry's kind.

    Returns
    -------
    str
        ``labels[key]``; else the schema field's ``title`` (list indices after it, e.g.
        ``x_0[2]``), subscripts as mathtext; else the key itself.
    """
    if labels and key in labels:
        return labels[key]
    found = field_at(key, kinds_of)
    if found is None or not found[0].title:
        return key
    title, indices = found[0].title, found[1]
    symbol, bracket, unit = title.partition(" [")
    return math_text(f"{symbol}{indices}{bracket}{unit}")


def axis_label(
    axis: Axis, labels: Mapping[str, str] | None = None, kinds_of: dict[str, str] | None = None
) -> str:
    """The label of a swept axis: its keys' labels (:func:`key_label`) joined by ' = '
    (a zip group: ``k_p = k_d``; each label once: two entries' R_delta.0 read R_Δ[0]);
    ``labels`` may also name the axis by its keys so joined
    (``"auxiliary.kp = auxiliary.kd"``)."""
    if labels and axis.label in labels:
        return labels[axis.label]
    return " = ".join(dict.fromkeys(key_label(k, labels, kinds_of) for k in axis.keys))


def tick_texts(values: Sequence[Any], tick_format: str | None = None) -> list[str]:
    """The tick texts of an axis's values, in their order.

    Numbers in ``tick_format`` (a format spec) if given, else with :data:`DIGITS`
    significant digits, more where two values would read the same, no exponent under
    1e5 and above 1e-4; lists element-wise (``[0, 1.5]``); anything else as text.
    """
    if tick_format is not None:
        return [_text(v, lambda x: format(x, tick_format)) for v in values]
    distinct = len({repr(v) for v in values})
    for digits in range(DIGITS, 16):
        texts = [_text(v, lambda x, d=digits: _compact(x, d)) for v in values]
        if len(set(texts)) >= distinct:
            return texts
    return texts


def _text(value: Any, number: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float, list, tuple)):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_text(v, number) for v in value) + "]"
    return str(number(value))


def _compact(value: float, digits: int) -> str:
    if isinstance(value, int):
        return str(value)
    text = f"{value:.{digits}g}"
    if "e" in text and 1e-4 <= abs(value) < 1e5:
        text = f"{value:.{max(digits - 1, 0)}f}".rstrip("0").rstrip(".")
    return text.replace("e+0", "e").replace("e-0", "e-").replace("e+", "e")
