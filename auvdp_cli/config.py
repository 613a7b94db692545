"""Scenario configuration: pydantic models of the YAML, loading, and dotted overrides.

The key names are the public contract (sweeps and ``--set`` address them by dotted path):
``name``, ``duration``, ``dt``, ``x0``, ``target``, ``auxiliary.kp``, ``auxiliary.kd``,
``limits.u_max``, ``limits.du_max``, ``plant.substeps``, ``metrics.*`` and a list
``controllers`` whose entries have a ``kind`` (pd | nmpc | inmpc), a ``name`` and their own
keys. In a dotted path a controller entry is named by its index or by its name.
"""

from __future__ import annotations

import copy
import math
import re
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from auvdp_cli.errors import ConfigError, did_you_mean
from auvdp_cli.yamlio import dump_yaml, parse_yaml

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Matrix = list[Any]

_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


def _safe_name(name: str) -> str:
    """A name that becomes a file or folder name: no separators, no '..', not hidden."""
    if not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise ValueError(
            f"{name!r} cannot be used as a file name: use letters, digits, '_', '-', '.'"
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
        raise ValueError("expected a positive number or 3 positive diagonal entries")
    return value


Gain = Annotated[Union[Positive, list[Finite]], AfterValidator(_gain_check)]
Q6 = Annotated[Matrix, _matrix_check(6, definite=False)]
P6 = Annotated[Matrix, _matrix_check(6, definite=False)]
R3 = Annotated[Matrix, _matrix_check(3, definite=True)]


class Record(BaseModel):
    """Frozen, strict, and unknown keys rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)


_Ki = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class Auxiliary(Record):
    """The auxiliary PD law (5), shared by the PD baseline and the NMPCs' h(x); with
    ``ki`` > 0 it gains an integral term (the PID-type law of the paper's abstract)."""

    kp: Gain = Field(10.0, description="K_p: a number (times I) or 3 diagonal entries")
    kd: Gain = Field(10.0, description="K_d: a number (times I) or 3 diagonal entries")
    ki: Union[_Ki, Annotated[list[_Ki], Field(min_length=3, max_length=3)]] = Field(
        0.0, description="K_i of the integral term; 0: the paper's PD law"
    )
    integral_limit: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(
        100.0, description="anti-windup: |K_i integral| <= this, per axis, N and N m"
    )


class Limits(Record):
    """Actuator limits of the thrusters."""

    u_max: Positive = Field(500.0, description="|u_i| <= u_max, N (4c)")
    du_max: Positive = Field(100.0, description="|u_i(t_k) - u_i(t_k-1)| <= du_max, N (18)")


NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Scale3 = Union[Positive, Annotated[list[Positive], Field(min_length=3, max_length=3)]]
Scale4 = Union[Positive, Annotated[list[Positive], Field(min_length=4, max_length=4)]]


class Mismatch(Record):
    """The plant's model against the controllers' (the Falcon's): factors on M (inertia
    with added mass), the linear and the quadratic damping (surge, sway, yaw) and the
    columns of B (per thruster). All 1: no mismatch."""

    M: Scale3 = 1.0
    linear_damping: Scale3 = 1.0
    quadratic_damping: Scale3 = 1.0
    B: Scale4 = 1.0


class Plant(Record):
    """The simulated plant: (3) integrated with RK4 under a zero-order hold."""

    substeps: int = Field(20, ge=1, description="RK4 steps per sampling period")
    mismatch: Mismatch = Mismatch()


class Wave(Record):
    """One sinusoid of a slowly varying force: amplitude * sin(2 pi t / period + phase)."""

    amplitude: Vec3
    period: Positive = Field(description="s")
    phase: Finite = 0.0


class Disturbance(Record):
    """The external force w of (1), held over each sampling period: a constant (current
    load), sinusoids (wave-like) and Gaussian noise (seeded). N, N, N m."""

    frame: Literal["body", "inertial"] = "inertial"
    constant: Vec3 = [0.0, 0.0, 0.0]
    waves: list[Wave] = Field(default_factory=list)
    noise_std: Annotated[list[NonNegative], Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    seed: int = 0


class Measurement(Record):
    """Gaussian noise on the state fed to the controllers (seeded); the plant's true state
    is what the run logs as ``x``, the measured one as ``x_meas``."""

    noise_std: Annotated[list[NonNegative], Field(min_length=6, max_length=6)] = [0.0] * 6
    seed: int = 0


class Fault(Record):
    """Thruster ``thruster`` (1..4) delivers ``capacity`` times its command from ``start``."""

    thruster: int = Field(ge=1, le=4)
    start: NonNegative = Field(0.0, description="s")
    capacity: Annotated[float, Field(ge=0, le=1)] = 0.0


class Metrics(Record):
    """Tolerances of the settling time."""

    settle_position: Positive = Field(0.1, description="position error tolerance, m")
    settle_heading: Positive = Field(0.05, description="heading error tolerance, rad")
    steady_window: Positive = Field(10.0, description="steady-state error over the last ..., s")
    divergence_bound: Positive = Field(
        1e3, description="a run stops as diverged beyond this ||error||_2"
    )


class Prediction(Record):
    """The NMPC's internal discretization of (3)."""

    method: Literal["rk4", "euler"] = "rk4"
    substeps: int = Field(1, ge=1, description="integration steps per sampling period")


class MonteCarlo(Record):
    """Random initial errors in a ball around the target (by default the region of
    attraction (17)) with random disturbance and measurement seeds: one more sweep axis."""

    samples: int = Field(ge=1)
    seed: int = 0
    radius: Positive | None = Field(None, description="ball radius; default: (17)")
    state: Literal["pose", "full"] = Field(
        "pose", description="pose: x, y, psi in the ball, at rest; full: all six states"
    )


class SweepSpec(Record):
    """Parameter study for ``auvdp sweep``: the Cartesian product of ``grid`` axes and of
    the ``zip`` group (its keys move together, one axis). Values are lists, or the strings
    ``"start:stop:step"`` (stop included when on the step) and ``"linspace(a, b, n)"``."""

    grid: dict[str, Union[list[Any], str]] = Field(default_factory=dict)
    zip: dict[str, Union[list[Any], str]] = Field(default_factory=dict)
    montecarlo: MonteCarlo | None = None


class ControllerSpec(Record):
    """Keys every controller entry has."""

    kind: str
    name: SafeName = ""

    @model_validator(mode="before")
    @classmethod
    def _default_name(cls, data: Any) -> Any:
        if isinstance(data, dict) and not data.get("name"):
            return {**data, "name": data.get("kind", "")}
        return data


class PDSpec(ControllerSpec):
    """The multivariate nonlinear PD law (5) with allocation (10), saturated to u_max."""

    kind: Literal["pd"]


class DisturbanceEstimate(Record):
    """An estimate w_hat of a constant external force, fed to the NMPC's prediction model
    and h(x) for offset-free DP (see auvdp_cli/controllers/observer.py)."""

    gain: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = Field(
        0.2, description="observer gain L in (0, 1]; 1: a constant force in one sample"
    )
    limit: Positive | None = Field(None, description="clamp |w_hat_i| <= limit, N and N m")


class NMPCSpec(ControllerSpec):
    """Problem (4): thrusts as decision variables, |u_i| <= u_max, contraction (4d)."""

    kind: Literal["nmpc"]
    horizon: int = Field(5, ge=1, description="prediction horizon N, samples")
    Q: Q6 = [1e4, 1e4, 1e2, 1e1, 1e1, 1e1]
    R: R3 = [5e-3, 5e-3, 5e-2]
    P: P6 = [1e3, 1e3, 1e1, 1.0, 1.0, 1.0]
    prediction: Prediction = Prediction()
    solver: Literal["sqp", "ipopt"] = Field(
        "sqp",
        description="NLP backend: sqp (SQP with HPIPM on the scaled NLP, compiled, IPOPT "
        "rescue) or ipopt (the NLP as written); see auvdp_cli/controllers/backends.py",
    )
    solver_options: dict[str, Union[bool, int, float, str]] = Field(default_factory=dict)
    disturbance_estimate: DisturbanceEstimate | None = Field(
        None, description="offset-free NMPC: estimate a constant force (off by default)"
    )
    max_solve_time: Positive | None = Field(
        None, description="time budget of a step, s: a slower solve is not applied (fallback)"
    )


class INMPCSpec(NMPCSpec):
    """Problem (19): forces as decision variables with the incremental input constraints."""

    kind: Literal["inmpc"]  # type: ignore[assignment]
    H: Positive = Field(200.0, description="||f(x, tau)||_inf <= H (19d)")
    tau_max: Positive | None = Field(None, description="(19c); default u_max / ||B+||_inf")
    dtau_max: Positive | None = Field(None, description="(19e); default du_max / (2 ||B+||_inf)")


Controller = Annotated[Union[PDSpec, NMPCSpec, INMPCSpec], Field(discriminator="kind")]
KINDS: dict[str, type[ControllerSpec]] = {"pd": PDSpec, "nmpc": NMPCSpec, "inmpc": INMPCSpec}


class Scenario(Record):
    """One DP experiment: the vehicle's start, the target, the limits and the controllers."""

    name: SafeName
    duration: Positive = Field(description="simulated time, s")
    dt: Positive = Field(description="sampling period delta, s")
    x0: Annotated[list[Finite], Field(min_length=6, max_length=6)]
    target: Annotated[list[Finite], Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    auxiliary: Auxiliary = Auxiliary()
    limits: Limits = Limits()
    plant: Plant = Plant()
    disturbance: Disturbance = Disturbance()
    measurement: Measurement = Measurement()
    faults: list[Fault] = Field(default_factory=list)
    metrics: Metrics = Metrics()
    controllers: Annotated[list[Controller], Field(min_length=1)]
    sweep: SweepSpec | None = None

    @model_validator(mode="after")
    def _check(self) -> Scenario:
        if self.duration < self.dt:
            raise ValueError(f"duration {self.duration} is shorter than one sample dt={self.dt}")
        names = [c.name for c in self.controllers]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"controller names must be unique, repeated: {', '.join(dupes)}")
        return self

    @property
    def steps(self) -> int:
        """Number of sampling periods K = round(duration / dt)."""
        return round(self.duration / self.dt)

    def only(self, names: list[str]) -> Scenario:
        """The same scenario with only the named controllers (kinds match unnamed ones)."""
        known = [c.name for c in self.controllers]
        missing = [n for n in names if n not in known]
        if missing:
            raise ConfigError(
                [
                    (
                        "--only",
                        f"no controller named {n!r}{did_you_mean(n, known)}; "
                        f"the scenario has: {', '.join(known)}",
                    )
                    for n in missing
                ]
            )
        keep = [c for c in self.controllers if c.name in names]
        return self.model_copy(update={"controllers": keep})

    def to_dict(self) -> dict[str, Any]:
        """The fully resolved scenario as plain data (defaults filled in, no sweep)."""
        return self.model_dump(mode="json", exclude={"sweep"})

    def to_yaml(self) -> str:
        """The fully resolved scenario as YAML text, enough to rerun it."""
        return dump_yaml(self.to_dict())


# --- loading -------------------------------------------------------------------------


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read a scenario YAML file, apply ``KEY=VALUE`` overrides and validate it.

    Raises
    ------
    ConfigError
        With one problem per wrong key, naming the file, the key, the value and what was
        expected.
    """
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError([("", "file not found")], source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError([("", f"cannot read the file: {exc}")], source) from None
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([("", f"malformed YAML{at}: {problem}")], source) from None
    return scenario_from_dict(data, overrides, source)


def scenario_from_dict(
    data: Any, overrides: list[str] | None = None, source: str = "<config>"
) -> Scenario:
    """Validate a scenario given as plain data (a parsed YAML document)."""
    if data is None:
        raise ConfigError([("", "the document is empty: expected a mapping of keys")], source)
    if not isinstance(data, dict):
        raise ConfigError(
            [("", f"expected a mapping of keys at the top, got {type(data).__name__}")], source
        )
    data = copy.deepcopy(data)
    for item in overrides or []:
        apply_override(data, item)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_problems(exc, data), source) from None


def apply_override(data: dict[str, Any], item: str) -> None:
    """Set ``KEY=VALUE`` (dotted key, YAML-typed value) in a raw scenario mapping, in place.

    A path must name a key the schema knows (present in the file or not); controller
    entries are named by index or by name.
    """
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError([(item, "expected KEY=VALUE, e.g. auxiliary.kp=5")], "--set")
    try:
        value = parse_yaml(text)
    except yaml.YAMLError:
        value = text  # not YAML: take it as the string it is
    set_path(data, key.strip(), value)


def set_path(data: dict[str, Any], key: str, value: Any, source: str = "--set") -> None:
    """Set a dotted key of a raw scenario mapping to a value, in place (see
    :func:`apply_override`)."""
    node: Any = data
    path: list[Any] = []
    parts = key.split(".")
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            index = _list_index(node, part, ".".join(parts[: i + 1]), key, source)
            path.append(index)
            if last:
                node[index] = value
                return
            node = node[index]
            continue
        if not isinstance(node, dict):
            where = ".".join(parts[:i])
            raise ConfigError([(key, f"{where} is {_show(node)}, not a mapping")], source)
        model = _model_at(path, data)
        if model is not None and part not in model.model_fields:
            hint = did_you_mean(part, sorted(model.model_fields))
            where = ".".join(parts[:i]) or "the top level"
            raise ConfigError([(key, f"no key {part!r} at {where}{hint}")], source)
        path.append(part)
        if last:
            node[part] = value
            return
        if node.get(part) is None:
            node[part] = {}
        node = node[part]


def _list_index(node: list[Any], part: str, here: str, key: str, source: str) -> int:
    if re.fullmatch(r"-?[0-9]+", part) and -len(node) <= int(part) < len(node):
        return int(part)
    names = [str(e.get("name") or e.get("kind")) for e in node if isinstance(e, dict)]
    if part in names:
        return names.index(part)
    hint = did_you_mean(part, names)
    raise ConfigError(
        [(key, f"no entry {part!r} at {here}{hint}: use an index below {len(node)} or a name")],
        source,
    )


def _entry_model(entry: Any) -> type[BaseModel] | None:
    return KINDS.get(str(entry.get("kind"))) if isinstance(entry, dict) else None


def _model_at(path: list[Any], data: dict[str, Any]) -> type[BaseModel] | None:
    """The model that validates the mapping at ``path`` in ``data``, or None (free form)."""
    model: type[BaseModel] | None = Scenario
    i = 0
    while model is not None and i < len(path):
        if model is Scenario and path[i] == "controllers":
            model = _entry_model(_lookup(data, path[: i + 2])) if i + 1 < len(path) else None
            i += 2
            continue
        field = model.model_fields.get(str(path[i]))
        model = _record_of(field.annotation) if field else None
        i += 1
    return model


def _record_of(annotation: Any) -> type[BaseModel] | None:
    """The model of a field's annotation: the model itself, or the one of ``Model | None``."""
    for ann in (annotation, *typing.get_args(annotation)):
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            return ann
    return None


# --- error messages ------------------------------------------------------------------


def _problems(exc: ValidationError, data: dict[str, Any]) -> list[tuple[str, str]]:
    problems = []
    for err in exc.errors():
        loc = _clean_loc(err["loc"], data)
        path = ".".join(str(p) for p in loc)
        problems.append((path, _message(err, loc, data)))
    return problems


def _clean_loc(loc: tuple[Any, ...], data: dict[str, Any]) -> list[Any]:
    """Drop pydantic's union tags (the controller kind, 'list[...]' of matrices)."""
    out: list[Any] = []
    for part in loc:
        if isinstance(part, str) and (
            part in KINDS and out[:1] == ["controllers"] and len(out) == 2
        ):
            continue
        if isinstance(part, str) and (part.startswith(("list[", "float", "function-after"))):
            continue
        out.append(part)
    return out


def _message(err: Any, loc: list[Any], data: dict[str, Any]) -> str:
    kind = err["type"]
    value = err.get("input")
    if kind == "extra_forbidden":
        model = _model_at(loc[:-1], data)
        known = sorted(model.model_fields) if model else []
        hint = did_you_mean(str(loc[-1]), known)
        return f"unknown key{hint}" + ("" if hint or not known else f"; known: {', '.join(known)}")
    if kind == "missing":
        return "required key is missing"
    if kind == "union_tag_invalid" or kind == "union_tag_not_found":
        got = value.get("kind") if isinstance(value, dict) else value
        return f"kind {got!r} is not one of {', '.join(KINDS)}{did_you_mean(str(got), list(KINDS))}"
    msg = str(err["msg"]).removeprefix("Value error, ")
    if kind.endswith("_type") or kind in (
        "literal_error",
        "greater_than",
        "greater_than_equal",
        "less_than",
        "less_than_equal",
        "too_short",
        "too_long",
        "finite_number",
    ):
        return f"{msg} (got {_show(value)})"
    return msg


def _lookup(data: Any, loc: list[Any]) -> Any:
    node = data
    for part in loc:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _show(value: Any) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
