"""Loading stages as values: what a stage is, owned in one place.

A stage is a small frozen dataclass. It owns its cell control (per axis: strain-controlled
at a rate, or stress-controlled by the servo at each assembly's target), its parameters (the
per-step increment, cyclic reversals, a strain path's segments), the sizing of its neighbor
lists (the narrowest cell and the largest tilt it reaches), whether it needs the frictional
law, its stop rule (a final step per assembly) and its name in errors. :func:`granjax.dem.run`
runs any of them on a batch with a list of recorders (:mod:`granjax.dem.recorders`).

- :class:`Compaction` -- random sparse mixtures compacted isotropically to p (the scene's
  compaction protocol, ``fast`` or ``peer``): :func:`granjax.dem.compact`.
- :class:`Biaxial` -- the paper's: the width shrinks by ``increment`` of engineering strain
  per step, the height servoed on p = (s11 + s22) / 2.
- :class:`SimpleShear` -- the cell tilts by ``increment`` of shear strain per step (LAMMPS
  ``fix deform xy erate``: t = t0 + gamma Ly0), the height servoed on p, or fixed
  (``constant_volume``); the tilt is folded into |t| <= Lx / 2 by flips to the equivalent
  lattice, so any strain is reached.
- :class:`Isotropic` -- both sides strained at ``increment`` per step (compression > 0,
  expansion < 0), no servo.
- :class:`StrainPath` -- piecewise constant velocity gradients (:class:`Segment`), each axis
  strain- or stress-controlled.

:class:`Biaxial` and :class:`SimpleShear` are cyclic with ``cycles`` and ``amplitude``: the
strain goes 0 -> +A -> -A -> 0 per cycle, reversing at +-A (:func:`granjax.dem.cell.strain_wave`);
their ``strain`` is then the signed strain and ``path_strain`` the accumulated path.

Every increment may be one value or one per assembly (an inertial-number series in one
batch): each assembly stops at its own final step (it is frozen there).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence

import numpy as np

#: The narrowest cell a stage is sized for, as a fraction of its narrowest side (a servoed
#: side may fall a little below its start).
SIDE_MARGIN = 0.97

STAGE_NAMES = ("compaction", "biaxial", "simple_shear", "isotropic", "strain_path")


def _increments(value, default: float, b: int, name: str) -> np.ndarray:
    """(B,) float64 increments: ``default`` for None, one value, or one per assembly."""
    if value is None:
        return np.full(b, float(default))
    arr = np.atleast_1d(np.asarray(value, np.float64))
    if arr.size == 1:
        arr = np.full(b, float(arr[0]))
    if arr.shape != (b,):
        raise ValueError(f"{name}: increment has {arr.size} values for {b} assemblies "
                         "(allowed: one, or one per assembly)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: increment = {arr.tolist()} is out of range (allowed: finite)")
    return arr


def _tuple(value):
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, np.float64))
    return tuple(float(v) for v in arr)


class Stage:
    """What every stage provides (see the module docstring); subclasses are frozen
    dataclasses."""

    name = "stage"
    control = "fixed"
    tilted = False

    def frictional(self, friction) -> bool:
        """Whether the stage needs the frictional law (False: every mu is 0)."""
        return not bool(np.all(np.asarray(friction) == 0))

    def increments(self, scene, b: int) -> np.ndarray:
        """(B,) per-step increments of the batch."""
        return _increments(getattr(self, "increment", None), scene.increment, b, self.name)

    def half_period(self, increments: np.ndarray) -> np.ndarray:
        """(B,) steps between strain reversals (0: monotonic)."""
        return np.zeros(increments.shape, np.int64)

    def final_steps(self, increments: np.ndarray) -> np.ndarray:
        """(B,) the step at which each assembly stops."""
        raise NotImplementedError

    def params(self, scene, b: int) -> dict:
        """Keyword arguments of :func:`granjax.dem.make_params` this stage sets."""
        inc = self.increments(scene, b)
        return {"increment": inc, "half_period": self.half_period(inc)}

    def strain_at(self, step, increments: np.ndarray):
        """The signed strain (this stage's measure) of assemblies at ``step`` (B,)."""
        step = np.asarray(step, np.int64)
        m = self.half_period(increments)
        return _wave(step, m) * increments

    def path_at(self, step, increments: np.ndarray):
        """The accumulated path |d strain| summed, at ``step`` (B,)."""
        return np.asarray(step, np.int64) * np.abs(increments)

    def step_of(self, strain: float, increments: np.ndarray) -> np.ndarray:
        """(B,) the step at which each assembly's path strain is ``strain`` (whole steps)."""
        return np.rint(float(strain) / np.abs(increments)).astype(np.int64)

    def list_sizing(self, boxes: np.ndarray, increments: np.ndarray) -> dict:
        """Keyword arguments of :func:`granjax.dem.reallocate` for the stage's extreme."""
        return {"min_side": SIDE_MARGIN * float(np.min(boxes))}

    def to_json(self) -> str:
        """The stage as JSON (``{"stage": name, ...fields}``), read by :func:`stage_from_json`."""
        fields = dataclasses.asdict(self)
        return json.dumps({"stage": self.name, **fields})


def _wave(step, half_period):
    """numpy twin of :func:`granjax.dem.cell.strain_wave`."""
    step = np.asarray(step, np.int64)
    m = np.maximum(np.asarray(half_period, np.int64), 1)
    k = np.mod(step, 4 * m)
    wave = np.where(k <= m, k, np.where(k <= 3 * m, 2 * m - k, k - 4 * m))
    return np.where(np.asarray(half_period) > 0, wave, step)


def _check_strain(name, strain, cycles, amplitude):
    if cycles is None:
        if amplitude is not None:
            raise ValueError(f"{name}: amplitude = {amplitude} needs cycles (allowed: set "
                             "both for cyclic loading, or neither)")
        if strain is None or not np.isfinite(strain) or not strain > 0:
            raise ValueError(f"{name}: strain = {strain} is out of range (allowed: > 0)")
        return
    if strain is not None:
        raise ValueError(f"{name}: strain = {strain} with cycles = {cycles} (allowed: a cyclic "
                         "stage ends after its cycles; give no strain)")
    if int(cycles) != cycles or cycles < 1:
        raise ValueError(f"{name}: cycles = {cycles} is out of range (allowed: an integer >= 1)")
    if amplitude is None or not np.isfinite(amplitude) or not amplitude > 0:
        raise ValueError(f"{name}: amplitude = {amplitude} is out of range (allowed: > 0)")


class _Shearing(Stage):
    """Biaxial and simple shear: monotonic to ``strain`` or ``cycles`` of +-``amplitude``."""

    def __post_init__(self):
        _check_strain(self.name, self.strain, self.cycles, self.amplitude)
        if self.increment is not None:
            inc = np.atleast_1d(np.asarray(self.increment, np.float64))
            if not np.all(inc > 0):
                raise ValueError(f"{self.name}: increment = {inc.tolist()} is out of range "
                                 "(allowed: > 0)")
            object.__setattr__(self, "increment", _tuple(self.increment))

    @property
    def cyclic(self) -> bool:
        return self.cycles is not None

    def half_period(self, increments):
        if not self.cyclic:
            return np.zeros(increments.shape, np.int64)
        m = np.rint(self.amplitude / increments).astype(np.int64)
        if np.any(m < 1):
            raise ValueError(f"{self.name}: amplitude = {self.amplitude} is below one "
                             f"increment {increments.tolist()} (allowed: >= the increment)")
        return m

    def final_steps(self, increments):
        if self.cyclic:
            return 4 * int(self.cycles) * self.half_period(increments)
        return np.rint(self.strain / increments).astype(np.int64)

    def total_path(self) -> float:
        """The accumulated path strain at the end (the monotonic strain, or 4 A cycles)."""
        return 4 * self.cycles * self.amplitude if self.cyclic else float(self.strain)


@dataclasses.dataclass(frozen=True)
class Biaxial(_Shearing):
    """Biaxial compression at constant mean stress (the paper's).

    Lx = Lx0 (1 - w(n) increment) exactly at step n (w(n) = n, or the cyclic wave), Ly
    servoed on p = (s11 + s22) / 2 with the isochoric feed-forward.

    Attributes:
      strain: final engineering strain (monotonic), or None with ``cycles``.
      increment: engineering strain per step (one, or one per assembly; None: the scene's).
      cycles, amplitude: cyclic loading, ``cycles`` reversals of +-``amplitude``.
    """

    strain: float | None = None
    increment: float | tuple | None = None
    cycles: int | None = None
    amplitude: float | None = None

    name = "biaxial"
    control = "biaxial"

    def list_sizing(self, boxes, increments):
        reach = self.total_path() if not self.cyclic else float(self.amplitude)
        reach = min(reach, 0.9)
        side = min(float(np.min(boxes[:, 0])) * (1 - reach), float(np.min(boxes[:, 1])))
        return {"min_side": SIDE_MARGIN * side}


@dataclasses.dataclass(frozen=True)
class SimpleShear(_Shearing):
    """Simple shear: the cell tilts by ``increment`` of shear strain per step.

    t = t0 + w(n) increment Ly0 exactly at step n (LAMMPS ``fix deform xy erate``,
    gamma = (t - t0) / Ly0), Lx fixed, Ly servoed on p = (s11 + s22) / 2 or fixed
    (``constant_volume``); the cell flips to the equivalent lattice (t -> t - Lx) when
    |t| passes Lx / 2.

    Attributes:
      strain: final shear strain gamma (monotonic), or None with ``cycles``.
      increment: shear strain per step (one, or one per assembly; None: the scene's).
      cycles, amplitude: cyclic shear, ``cycles`` reversals of +-``amplitude``.
      constant_volume: no servo (Ly fixed) instead of constant p.
    """

    strain: float | None = None
    increment: float | tuple | None = None
    cycles: int | None = None
    amplitude: float | None = None
    constant_volume: bool = False

    name = "simple_shear"
    control = "simple_shear"
    tilted = True

    def params(self, scene, b):
        out = super().params(scene, b)
        out["servo_axes"] = (0.0, 0.0) if self.constant_volume else (0.0, 1.0)
        return out

    def list_sizing(self, boxes, increments):
        # |t| <= Lx / 2 after the flips; the height may fall a little below its start
        ratio = float(np.max(0.5 * boxes[:, 0] / (SIDE_MARGIN * boxes[:, 1])))
        return {"min_side": SIDE_MARGIN * float(np.min(boxes)), "tilt_ratio": ratio}


@dataclasses.dataclass(frozen=True)
class Isotropic(Stage):
    """Isotropic compression (``increment`` > 0) or expansion (< 0) at a strain rate:
    both sides L = L (1 - increment) each step, no servo.

    Attributes:
      strain: the final volumetric measure, engineering strain of each side (> 0 for
        compression, < 0 for expansion: the sign of ``increment``).
      increment: strain of each side per step (one, or one per assembly).
    """

    strain: float
    increment: float | tuple

    name = "isotropic"
    control = "path"
    tilted = True

    def __post_init__(self):
        inc = np.atleast_1d(np.asarray(self.increment, np.float64))
        if not np.all(np.isfinite(inc)) or np.any(inc == 0) or not np.all(
                np.sign(inc) == np.sign(self.strain)):
            raise ValueError(f"isotropic: increment = {inc.tolist()} is out of range (allowed: "
                             f"non-zero, of the sign of strain = {self.strain})")
        if not np.isfinite(self.strain) or not -1 < self.strain < 0.9 or self.strain == 0:
            raise ValueError(f"isotropic: strain = {self.strain} is out of range (allowed: "
                             "-1 < strain < 0.9, not 0)")
        object.__setattr__(self, "increment", _tuple(self.increment))

    def params(self, scene, b):
        inc = self.increments(scene, b)
        return {"increment": inc, "half_period": np.zeros(b, np.int64),
                "servo_axes": (0.0, 0.0),
                "rates": np.stack([inc, inc, np.zeros(b)], axis=1)}

    def final_steps(self, increments):
        # (1 - e)^n = 1 - strain: the side's engineering strain reached at step n
        return np.rint(np.log1p(-self.strain) / np.log1p(-increments)).astype(np.int64)

    def strain_at(self, step, increments):
        return 1 - (1 - increments) ** np.asarray(step, np.float64)

    def path_at(self, step, increments):
        return np.abs(self.strain_at(step, increments))

    def step_of(self, strain, increments):
        return np.rint(np.log1p(-np.sign(increments) * float(strain))
                       / np.log1p(-increments)).astype(np.int64)

    def list_sizing(self, boxes, increments):
        shrink = max(0.0, float(self.strain))
        return {"min_side": SIDE_MARGIN * float(np.min(boxes)) * (1 - shrink),
                "density": 1.0 / (1 - shrink) ** 2}



@dataclasses.dataclass(frozen=True)
class Segment:
    """One piece of a :class:`StrainPath`: ``steps`` steps of a constant velocity gradient.

    Attributes:
      steps: number of steps (>= 1).
      rates: (e_xx, e_yy, g_xy) per step: compression of each side (> 0 shortens it) and
        the shear strain per step (the tilt grows by g_xy Ly per step).
      stress: (x, y) True where that side is stress-controlled (the servo holds sigma_aa at
        the assembly's target p0; its rate in ``rates`` is then ignored).
    """

    steps: int
    rates: tuple = (0.0, 0.0, 0.0)
    stress: tuple = (False, False)

    def __post_init__(self):
        if int(self.steps) != self.steps or self.steps < 1:
            raise ValueError(f"Segment: steps = {self.steps} is out of range (allowed: an "
                             "integer >= 1)")
        rates = tuple(float(r) for r in self.rates)
        if len(rates) != 3 or not all(np.isfinite(rates)) or max(abs(r) for r in rates) >= 0.01:
            raise ValueError(f"Segment: rates = {self.rates} is out of range (allowed: three "
                             "finite values (e_xx, e_yy, g_xy), each |.| < 0.01 per step)")
        if len(tuple(self.stress)) != 2:
            raise ValueError(f"Segment: stress = {self.stress} is out of range (allowed: two "
                             "booleans (x, y))")
        object.__setattr__(self, "steps", int(self.steps))
        object.__setattr__(self, "rates", rates)
        object.__setattr__(self, "stress", tuple(bool(s) for s in self.stress))


@dataclasses.dataclass(frozen=True)
class StrainPath(Stage):
    """A user's strain path: :class:`Segment` after segment, each a constant velocity
    gradient G per step, H_{n+1} = (I + G) H_n, each axis strain- or stress-controlled.

    The history's ``strain`` is the accumulated path sum_n max|G| (the largest rate of
    each step), its ``shear_strain`` the tilt's (t + flips Lx - t0) / Ly0.

    Attributes:
      segments: the segments, in order.
    """

    segments: tuple

    name = "strain_path"
    control = "path"
    tilted = True

    def __post_init__(self):
        segs = tuple(s if isinstance(s, Segment) else Segment(**s) for s in self.segments)
        if not segs:
            raise ValueError("strain_path: segments = () is out of range (allowed: one or "
                             "more Segment)")
        object.__setattr__(self, "segments", segs)

    def increments(self, scene, b):
        return np.full(b, max(max(abs(r) for r in s.rates) for s in self.segments))

    def ends(self) -> list[int]:
        """The step at which each segment ends."""
        return list(np.cumsum([s.steps for s in self.segments]).astype(int))

    def segment_params(self, k: int, b: int) -> dict:
        """make_params keyword arguments of segment ``k``."""
        seg = self.segments[k]
        return {"servo_axes": tuple(1.0 if s else 0.0 for s in seg.stress),
                "rates": np.broadcast_to(np.asarray(seg.rates), (b, 3)),
                "half_period": np.zeros(b, np.int64)}

    def params(self, scene, b):
        return {"increment": self.increments(scene, b), **self.segment_params(0, b)}

    def final_steps(self, increments):
        return np.full(increments.shape, self.ends()[-1], np.int64)

    def strain_at(self, step, increments):
        step = np.asarray(step, np.int64)
        total = np.zeros(step.shape)
        start = 0
        for seg in self.segments:
            n = np.clip(step - start, 0, seg.steps)
            total = total + n * max(abs(r) for r in seg.rates)
            start += seg.steps
        return total

    def path_at(self, step, increments):
        return self.strain_at(step, increments)

    def step_of(self, strain, increments):
        steps = np.arange(self.ends()[-1] + 1)
        path = self.strain_at(steps, np.full(steps.shape, increments[0]))
        return np.full(increments.shape, int(np.argmin(np.abs(path - float(strain)))))

    def list_sizing(self, boxes, increments):
        # the extreme of the cell on the prescribed rates (the servoed sides held)
        lo = np.asarray(boxes, np.float64).min(axis=0)
        side, grow = np.array(lo), 1.0
        for seg in self.segments:
            for a in range(2):
                if not seg.stress[a]:
                    side[a] = side[a] * min(1.0, (1 - seg.rates[a]) ** seg.steps)
                    grow = grow / min(1.0, (1 - seg.rates[a]) ** seg.steps)
        ratio = float(0.5 * np.max(boxes[:, 0]) / (SIDE_MARGIN * float(side[1])))
        return {"min_side": SIDE_MARGIN * float(np.min(side)), "density": grow,
                "tilt_ratio": ratio}

    def to_json(self):
        return json.dumps({"stage": self.name, "segments": [dataclasses.asdict(s)
                                                           for s in self.segments]})


@dataclasses.dataclass(frozen=True)
class Compaction(Stage):
    """Isotropic compaction of random sparse mixtures to each assembly's p (the scene's
    compaction protocol: ``Scene.compaction_*``, ``Scene.with_compaction``); it stops each
    assembly at rest at p0. Run by :func:`granjax.dem.compact` (the stage's own start:
    mixtures, not a packing).

    Attributes:
      protocol: a name of :data:`granjax.dem.COMPACTION_PROTOCOLS`, or None: the scene's
        settings as they are.
    """

    protocol: str | None = None

    name = "compaction"
    control = "isotropic"

    def frictional(self, friction=None):
        return False


_TYPES = {"biaxial": Biaxial, "simple_shear": SimpleShear, "isotropic": Isotropic,
          "strain_path": StrainPath, "compaction": Compaction}


def stage_from_json(text: str) -> Stage:
    """Inverse of :meth:`Stage.to_json`."""
    data = json.loads(text)
    kind = data.pop("stage")
    if kind not in _TYPES:
        raise ValueError(f"stage = {kind!r} is not one of {tuple(_TYPES)}")
    if kind == "strain_path":
        return StrainPath(tuple(Segment(**s) for s in data["segments"]))
    return _TYPES[kind](**data)


def as_sequence(value) -> Sequence:
    """One value or a sequence, as a list."""
    return list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
