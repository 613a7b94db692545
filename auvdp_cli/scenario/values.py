"""The value types of the scenario keys, with their validators: finite and positive numbers,
gains, 3- and 6-vectors, weight matrices (checked for shape, symmetry and definiteness) and
names that become file names. The records of :mod:`auvdp_cli.scenario.schema` use them.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Union

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field

from auvdp_cli.scenario.yamlio import yaml12_number

#: A number's place takes a text that YAML 1.2 reads as a number (``'1e4'``, which
#: ``yaml.safe_load``, YAML 1.1, leaves as text) as that number; the rest stays strict.
YamlNumber = BeforeValidator(yaml12_number)


def _yaml12_numbers(value: Any) -> Any:
    """:func:`yaml12_number` on a value, the entries of a list and of its rows (a matrix)."""
    if not isinstance(value, list):
        return yaml12_number(value)
    return [
        [yaml12_number(e) for e in v] if isinstance(v, list) else yaml12_number(v) for v in value
    ]


def _yaml_numbers() -> BeforeValidator:
    """The same for a number, a list of them or a list of rows of them; a validator of its
    own for each type (the configuration reference names a type by its validators)."""
    return BeforeValidator(_yaml12_numbers)


Finite = Annotated[float, Field(allow_inf_nan=False), YamlNumber]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False), YamlNumber]
Matrix = list[Any]

_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


#: the longest name that becomes a file name (``<name>.h5``, ``<name>.log``, a folder): well
#: within the 255 bytes that file systems allow a file name
MAX_NAME = 128


def _safe_name(name: str) -> str:
    """A name that becomes a file or folder name: no separators, no '..', not hidden, at
    most :data:`MAX_NAME` characters."""
    if not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise ValueError(
            f"{name!r} cannot be used as a file name: use letters, digits, '_', '-', '.'"
        )
    if len(name) > MAX_NAME:
        raise ValueError(
            f"a name of {len(name)} characters cannot be used as a file name: at most {MAX_NAME}"
        )
    return name


SafeName = Annotated[str, AfterValidator(_safe_name)]


def as_matrix(value: Matrix | float, n: int) -> np.ndarray:
    """A config matrix as an (n, n) array: a list of n numbers is a diagonal, a scalar is
    a multiple of the identity."""
    if isinstance(value, (int, float)):
        return float(value) * np.eye(n)
    arr = np.asarray(value, dtype=float)
    return np.diag(arr) if arr.ndim == 1 else arr


def _finite(number: float) -> bool:
    try:
        return math.isfinite(number)
    except OverflowError:  # an int beyond the float range
        return False


def _show(value: Any) -> str:
    """A value as an error message quotes it (also used by :mod:`auvdp_cli.scenario.load`)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    try:
        text = repr(value)
    except ValueError:  # an integer of more than 4300 digits (Python's limit on int -> str)
        return f"an integer of about {int(abs(value).bit_length() * math.log10(2))} digits"
    return text if len(text) <= 60 else text[:57] + "..."


def _matrix_check(n: int, definite: bool) -> AfterValidator:
    kind = "positive definite" if definite else "positive semi-definite"

    def check(value: Matrix) -> Matrix:
        rows = [r if isinstance(r, list) else [r] for r in value]
        flat = [e for r in rows for e in r]
        if not all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in flat):
            raise ValueError(f"expected numbers, got {_show(value)}")
        if not all(_finite(e) for e in flat):
            raise ValueError(f"expected finite numbers, got {_show(value)}")
        try:
            arr = np.asarray(value, dtype=float)
        except ValueError:
            raise ValueError("expected rows of equal length") from None
        if arr.shape not in ((n,), (n, n)):
            raise ValueError(
                f"expected {n} diagonal entries or a {n}x{n} matrix, got shape "
                f"{'x'.join(map(str, arr.shape))}"
            )
        mat = as_matrix(value, n)
        if not np.allclose(mat, mat.T):
            raise ValueError("expected a symmetric matrix")
        low = float(np.linalg.eigvalsh(mat).min())
        if low < 0 or (definite and low <= 0):
            raise ValueError(f"expected a {kind} matrix, smallest eigenvalue is {low:g}")
        return value

    return AfterValidator(check)


def _gain_check(value: float | list[Finite]) -> float | list[Finite]:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape not in ((1,), (3,)) or not np.all(arr > 0):
        raise ValueError(
            f"expected a positive number or 3 positive diagonal entries, got {_show(value)}"
        )
    return value


Gain = Annotated[Union[Positive, list[Finite]], AfterValidator(_gain_check)]


def _per_thruster_check(value: Any) -> float | list[float]:
    numbers = value if isinstance(value, list) else [value]
    if not numbers or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in numbers
    ):
        raise ValueError(
            f"expected a positive number, or a list of one per thruster, got {_show(value)}"
        )
    if not all(_finite(v) and v > 0 for v in numbers):
        raise ValueError(f"expected positive finite numbers, got {_show(value)}")
    return [float(v) for v in value] if isinstance(value, list) else float(value)


#: a number for every thruster, or a list of one per thruster (the length is checked
#: against the vehicle by the scenario)
PerThruster = Annotated[Any, _yaml_numbers(), AfterValidator(_per_thruster_check)]
Q6 = Annotated[Matrix, _yaml_numbers(), _matrix_check(6, definite=False)]
P6 = Annotated[Matrix, _yaml_numbers(), _matrix_check(6, definite=False)]
R3 = Annotated[Matrix, _yaml_numbers(), _matrix_check(3, definite=True)]
#: a 3x3 weight that may be zero (the rate weight R_delta)
R3Semi = Annotated[Matrix, _yaml_numbers(), _matrix_check(3, definite=False)]


Ki = Annotated[float, Field(ge=0, allow_inf_nan=False), YamlNumber]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False), YamlNumber]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Scale3 = Union[Positive, Annotated[list[Positive], Field(min_length=3, max_length=3)]]
ScaleM = Union[Positive, Annotated[list[Positive], Field(min_length=1)]]  # one per thruster


class Record(BaseModel):
    """Frozen, strict, and unknown keys rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)
