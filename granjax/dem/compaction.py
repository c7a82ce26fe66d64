"""Isotropic compaction: random sparse mixtures servoed to the target mean stress.

Each assembly starts as a random sparse mixture (random sequential addition, no overlaps,
area fraction ``Scene.initial_packing_fraction``) in a square periodic cell; both sides then
follow the isotropic stress servo (:mod:`granjax.dem.cell`) with the compaction friction
(0 by default, for density) until |p / p0 - 1| < ``pressure_tolerance`` and the kinetic
energy per disk < ``kinetic_tolerance`` kn d^2 (the LAMMPS peer's stopping test). Each
assembly stops (is frozen) at its own step, so a batch gives the same packings as its
assemblies compacted one by one.

With compaction friction the kinetic energy includes the spins, and a rattler spinning
without contacts keeps its spin for ever: the viscous drag (``Scene.compaction_drag``) then
acts on the spins in every phase (preload included) as well as on the velocities in the
last, so that the packing can come to rest. A frictionless compaction has no spins.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import numpy as np

from granjax.dem import cell, driver, neighbors
from granjax.dem.integrator import DEMState
from granjax.dem.scene import Scene

#: The densest packing fraction a compaction is sized for (cells and pair buffers of its
#: neighbor lists): above the random close packing of disks (about 0.84), below the
#: hexagonal 0.907. A denser state only costs a reallocation.
DENSEST_PACKING = 0.88


#: The preload's stopping test (``Scene.compaction_preload``) as multiples of the final
#: pressure and kinetic-energy tolerances.
PRELOAD_TOLERANCE = (10.0, 100.0)

#: Pairs per disk within r_i + r_j + skin that a compaction's pair slots are sized for: the
#: compacted bidisperse packings of the default scene hold 2.6 at skin 0.2 d_small (a scene
#: that holds more regrows its lists once).
DENSE_PAIRS_PER_DISK = 2.6


@dataclasses.dataclass(frozen=True)
class Assemblies:
    """A batch of assemblies on the host side of the API.

    Attributes:
      scene: the scene.
      seeds: (B,) the random seeds of the mixtures.
      state: batched :class:`granjax.dem.integrator.DEMState` (leading assembly axis).
      friction, normal_stiffness, stiffness_ratio: (B,) shear-stage mu, kn, kt/kn.
      compaction_steps: (B,) steps each assembly took to compact (-1 if unknown).
      pressure: (B,) target mean stress p0 / kn of each assembly (None: the scene's).
      damping, tangential_damping: (B,) normal damping ratio and the tangential one as a
        fraction of it (None: the scene's).
    """

    scene: Scene
    seeds: tuple[int, ...]
    state: DEMState
    friction: np.ndarray
    normal_stiffness: np.ndarray
    stiffness_ratio: np.ndarray
    compaction_steps: np.ndarray
    pressure: np.ndarray | None = None
    damping: np.ndarray | None = None
    tangential_damping: np.ndarray | None = None

    def __post_init__(self):
        b = len(self.seeds)
        for name, default in (("pressure", self.scene.pressure),
                              ("damping", self.scene.damping_ratio),
                              ("tangential_damping", self.scene.tangential_damping)):
            v = driver.per_assembly(name, getattr(self, name), default, b)
            low_ok = v > 0 if name == "pressure" else v >= 0
            if not np.all(np.isfinite(v) & low_ok):
                raise ValueError(f"Assemblies: {name} = {v.tolist()} is out of range (allowed: "
                                 f"{'> 0' if name == 'pressure' else '>= 0'})")
            object.__setattr__(self, name, v)

    def loading(self) -> dict:
        """The per-assembly keyword arguments of :func:`granjax.dem.make_params` (B,) each:
        friction, normal_stiffness, stiffness_ratio, seeds, pressure, damping,
        tangential_damping."""
        return {"friction": self.friction, "normal_stiffness": self.normal_stiffness,
                "stiffness_ratio": self.stiffness_ratio, "seeds": self.seeds,
                "pressure": self.pressure, "damping": self.damping,
                "tangential_damping": self.tangential_damping}

    @property
    def size(self) -> int:
        return len(self.seeds)

    def radii(self) -> np.ndarray:
        """(B, N) float64 radii of each assembly (:meth:`Scene.batch_radii` of the seeds)."""
        return self.scene.batch_radii(self.seeds)

    def select(self, assemblies: Sequence[int]) -> Assemblies:
        """The sub-batch of the given assembly indices (in that order)."""
        idx = np.asarray(list(assemblies), dtype=np.int64)
        state = jax.tree_util.tree_map(lambda x: x[idx], self.state)
        return Assemblies(self.scene, tuple(self.seeds[k] for k in idx), state,
                          self.friction[idx], self.normal_stiffness[idx],
                          self.stiffness_ratio[idx], self.compaction_steps[idx],
                          self.pressure[idx], self.damping[idx], self.tangential_damping[idx])

    def with_friction(self, friction) -> Assemblies:
        """The same packings with new shear-stage friction coefficients (a friction sweep)."""
        mu = driver.per_assembly("friction", friction, self.scene.friction, self.size)
        if np.any(mu < 0):
            raise ValueError(f"friction must be >= 0, got {mu.tolist()}")
        return dataclasses.replace(self, friction=mu)

    def summary(self) -> list[dict]:
        """Per assembly: p / p0, packing fraction, contacts per disk, the mean normal force
        over kn and the mean geometric overlap of the touching pairs (the paper's "contact
        indentation"), each over the mean radius, and the compaction steps."""
        stresses, boxes, forces, positions, pairs = jax.device_get(
            (self.state.stress, self.state.box, self.state.normal_force, self.state.position,
             self.state.neighbors.idx))
        radii = self.radii()
        out = []
        for a in range(self.size):
            radius = radii[a]
            stress, box, fn = stresses[a], boxes[a], forces[a]
            branch, _ = neighbors.host_branches(np.asarray(positions[a], np.float64),
                                                np.asarray(box, np.float64), pairs[a])
            n = radius.size
            valid = (pairs[a][0] < n) & (pairs[a][1] < n)
            ii, jj = np.minimum(pairs[a][0], n - 1), np.minimum(pairs[a][1], n - 1)
            overlap = radius[ii] + radius[jj] - np.sqrt(np.sum(branch**2, axis=1))
            overlap = overlap[valid & (overlap > 0)]
            kn = float(self.normal_stiffness[a])
            p0 = float(self.pressure[a]) * kn
            touching = fn > 0
            out.append({
                "assembly": a,
                "seed": int(self.seeds[a]),
                "pressure_over_target": float(0.5 * np.trace(stress) / p0),
                "packing_fraction": float(np.pi * np.sum(radius**2) / np.prod(box)),
                "contacts_per_disk": float(2 * touching.sum() / radius.size),
                "mean_overlap_over_mean_radius": float(
                    fn[touching].mean() / kn / radius.mean()) if touching.any() else 0.0,
                "mean_indentation_over_mean_radius": float(
                    overlap.mean() / radius.mean()) if overlap.size else 0.0,
                "steps": int(self.compaction_steps[a]),
            })
        return out


def random_mixture(scene: Scene, seed: int, max_tries: int = 100_000):
    """A random sparse mixture: fractional positions (N, 2) and the square cell side.

    Random sequential addition, large disks first, no overlaps (periodic); the disks are
    :meth:`Scene.radii` of ``seed`` (a continuous distribution's sample of that assembly).

    Raises:
      ValueError: if a disk cannot be placed in ``max_tries`` attempts.
    """
    radius = scene.radii(seed)
    area = np.pi * np.sum(radius**2)
    side = float(np.sqrt(area / scene.initial_packing_fraction))
    rng = np.random.default_rng(seed)
    order = np.argsort(-radius, kind="stable")
    placed = np.zeros((radius.size, 2))
    done = []
    for k in order:
        for _ in range(max_tries):
            x = rng.random(2) * side
            if done:
                d = placed[done] - x
                d -= side * np.round(d / side)
                gap = np.sqrt(np.sum(d * d, axis=1)) - radius[done] - radius[k]
                if np.any(gap <= 0):
                    continue
            placed[k] = x
            done.append(k)
            break
        else:
            raise ValueError(f"random_mixture: could not place disk {k} (seed {seed})")
    return placed / side, side


def compact(scene: Scene, seeds: Sequence[int], *, friction=None, normal_stiffness=None,
            stiffness_ratio=None, progress: bool = True, chunk_length: int = 256,
            devices: int | None = None, pressure=None, damping=None,
            tangential_damping=None) -> Assemblies:
    """Compact random sparse mixtures isotropically to the target mean stress.

    Args:
      scene: the scene (sizes, stiffness, p, compaction settings).
      seeds: one seed per assembly.
      friction, normal_stiffness, stiffness_ratio: optional per-assembly (B,) values of the
        shear stage's mu, kn and kt/kn (default: the scene's). Compaction uses kn and kt/kn
        of each assembly and the scene's compaction friction (with friction, a scene
        without ``compaction_drag`` may never meet the rest test: rattlers keep spinning).
      progress: show a tqdm bar.
      chunk_length: steps per compiled chunk.
      devices: shard the batch over the first ``devices`` JAX devices (None: all that JAX
        sees; see :func:`granjax.dem.driver.default_devices`). The result does not depend on
        it.
      pressure, damping, tangential_damping: optional per-assembly (B,) p0 / kn and damping
        ratios (default: the scene's); each assembly is compacted to its own p0 with its own
        damping, and keeps them for the stages after.

    Returns:
      :class:`Assemblies` (batched state at p = p0, at rest).

    Raises:
      DEMError: on a loud failure, or if an assembly does not converge within
        ``scene.compaction_max_steps``.
    """
    seeds = tuple(int(s) for s in seeds)
    b = len(seeds)
    if b < 1:
        raise ValueError("compact: seeds must hold at least one seed")
    mu = driver.per_assembly("friction", friction, scene.friction, b)
    kn = driver.per_assembly("normal_stiffness", normal_stiffness, scene.normal_stiffness, b)
    ratio = driver.per_assembly("stiffness_ratio", stiffness_ratio, scene.stiffness_ratio, b)
    if np.any(mu < 0):
        raise ValueError(f"compact: friction must be >= 0, got {mu.tolist()}")
    if np.any(kn <= 0) or np.any(ratio <= 0):
        raise ValueError("compact: normal_stiffness and stiffness_ratio must be > 0")
    loading = Assemblies(scene, seeds, None, mu, kn, ratio, np.full(b, -1), pressure, damping,
                         tangential_damping)
    params = driver.make_params(scene, **dict(loading.loading(), friction=mu),
                                stage="compaction")
    mixtures = [random_mixture(scene, s) for s in seeds]
    position = np.stack([m[0] for m in mixtures])
    box = np.stack([[m[1], m[1]] for m in mixtures])
    eng = driver.engine_for(scene, "isotropic", compaction=True, chunk_length=chunk_length,
                            devices=devices, frictionless=scene.compaction_friction == 0)
    # the lists sized once for the stage's densest state (cells, pair buffers)
    area = np.pi * min(np.sum(r**2) for r in scene.batch_radii(seeds))  # the smallest cell
    min_side = float(np.sqrt(area / DENSEST_PACKING))
    density = float(np.max(box[:, 0] * box[:, 1])) / min_side**2
    state = driver.init_batch(eng, position, np.zeros_like(position),
                              np.zeros(position.shape[:2]), box, params, min_side=min_side,
                              density=density, pairs_per_disk=DENSE_PAIRS_PER_DISK)
    bar = progress_bar(progress, total=None, desc="compaction")

    def on_chunk(k, state_now, summary):
        if bar is not None:
            p = cell.mean_stress(summary.stress) / np.asarray(params.pressure_target)
            bar.set_postfix(done=int(np.sum(summary.done)), p_err=f"{np.max(np.abs(p - 1)):.2e}")
        return bool(np.all(summary.done))

    steps = 0
    try:
        if scene.compaction_preload > 1:
            host = jax.device_get(params)
            preload = params._replace(
                pressure_target=host.pressure_target * scene.compaction_preload,
                pressure_tolerance=host.pressure_tolerance * PRELOAD_TOLERANCE[0],
                kinetic_tolerance=host.kinetic_tolerance * PRELOAD_TOLERANCE[1],
                drag=np.ones_like(host.drag))
            state, steps = driver.run_until(eng, state, preload, scene.compaction_max_steps,
                                            stage="compaction", on_chunk=on_chunk,
                                            progress=bar)
            state = state.set(done=np.zeros(b, bool))
        state, steps = driver.run_until(eng, state, params, scene.compaction_max_steps,
                                        stage="compaction", start=steps, on_chunk=on_chunk,
                                        progress=bar)
    finally:
        if bar is not None:
            bar.close()
    done = np.asarray(state.done)
    if not done.all():
        a = int(np.nonzero(~done)[0][0])
        p = float(cell.mean_stress(np.asarray(state.stress[a])) / params.pressure_target[a])
        ke = float(state.kinetic[a]) / scene.n_disks
        raise driver.DEMError(
            f"compaction: assembly {a}, step {steps}: not converged after "
            f"{scene.compaction_max_steps} steps (p / p0 = {p:.6g}, kinetic energy "
            f"per disk = {ke:.3g})", assembly=a, step=steps, quantity="pressure", value=p)
    compaction_steps = np.asarray(state.step).copy()
    state = state.set(box0=state.box, step=np.zeros(b, np.int32), done=np.zeros(b, bool))
    return dataclasses.replace(loading, state=state, compaction_steps=compaction_steps)


def progress_bar(progress: bool, total, desc: str):
    """A tqdm bar of ``total`` steps labelled ``desc`` (None when ``progress`` is false)."""
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False)


def pressure_for_indentation(scene: Scene, seeds: Sequence[int], indentation: float, *,
                             tolerance: float = 0.02, max_iterations: int = 5,
                             progress: bool = True, devices: int | None = None, **kwargs):
    """The scene whose pressure gives packings a mean contact indentation of ``indentation``
    mean radii (the paper compacts "until the average contact indentation was 0.0002 times
    the average radius"), and those packings.

    The batch is compacted at ``scene.pressure``; its mean geometric indentation over the
    mean radius (:meth:`Assemblies.summary`, averaged over the batch) sets the next pressure,
    p <- p * indentation / measured (the overlaps of linear springs grow with p), and the
    mixtures are compacted again from the start at it, until the measured value is within
    ``tolerance`` (relative) of ``indentation``.

    Args:
      scene: the scene (its pressure is the first guess).
      seeds: the mixtures' seeds (as :func:`compact`).
      indentation: the target mean indentation / mean radius, in (0, 0.05).
      tolerance: relative tolerance on the batch mean.
      max_iterations: compactions at most.
      progress, devices, kwargs: as :func:`compact`.

    Returns:
      (scene with the found ``pressure``, :class:`Assemblies` compacted at it).

    Raises:
      ValueError: ``indentation`` or ``tolerance`` out of range.
      DEMError: no pressure within ``tolerance`` after ``max_iterations`` compactions.
    """
    if not 0 < indentation < 0.05:
        raise ValueError(f"pressure_for_indentation: indentation = {indentation} is out of "
                         "range (allowed: 0 < x < 0.05 mean radii)")
    if not 0 < tolerance < 1:
        raise ValueError(f"pressure_for_indentation: tolerance = {tolerance} is out of range "
                         "(allowed: 0 < x < 1)")
    measured = float("nan")
    for _ in range(max_iterations):
        packed = compact(scene, seeds, progress=progress, devices=devices, **kwargs)
        measured = float(np.mean([d["mean_indentation_over_mean_radius"]
                                  for d in packed.summary()]))
        if abs(measured / indentation - 1) <= tolerance:
            return scene, packed
        scene = dataclasses.replace(scene, pressure=scene.pressure * indentation / measured)
    raise driver.DEMError(
        f"compaction: mean indentation {measured:.4g} of the mean radius after "
        f"{max_iterations} compactions, target {indentation:.4g} (tolerance {tolerance:.0%})",
        quantity="indentation", value=measured)
