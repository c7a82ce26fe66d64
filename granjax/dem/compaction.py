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

from granjax.dem import cell, engine, loop
from granjax.dem.assemblies import Assemblies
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
            tangential_damping=None, rolling_friction=None, modulus=None, poisson_ratio=None,
            rolling_stiffness=None) -> Assemblies:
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
        sees; see :func:`granjax.dem.engine.default_devices`). The result does not depend on
        it.
      pressure, damping, tangential_damping: optional per-assembly (B,) p0 / kn and damping
        ratios (default: the scene's); each assembly is compacted to its own p0 with its own
        damping, and keeps them for the stages after.
      rolling_friction: optional per-assembly (B,) mu_r of the stages after (default: the
        scene's; compaction runs without a rolling part).
      modulus, poisson_ratio, rolling_stiffness: optional per-assembly (B,) law constants
        (:class:`~granjax.dem.Assemblies`); compaction uses each assembly's modulus and
        Poisson's ratio, at the smallest of their time steps.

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
    mu = engine.per_assembly("friction", friction, scene.friction, b)
    kn = engine.per_assembly("normal_stiffness", normal_stiffness, scene.normal_stiffness, b)
    ratio = engine.per_assembly("stiffness_ratio", stiffness_ratio, scene.stiffness_ratio, b)
    if np.any(mu < 0):
        raise ValueError(f"compact: friction must be >= 0, got {mu.tolist()}")
    if np.any(kn <= 0) or np.any(ratio <= 0):
        raise ValueError("compact: normal_stiffness and stiffness_ratio must be > 0")
    loading = Assemblies(scene, seeds, None, mu, kn, ratio, np.full(b, -1), pressure, damping,
                         tangential_damping, rolling_friction, modulus, poisson_ratio,
                         rolling_stiffness)
    params = engine.make_params(scene, **dict(loading.loading(), friction=mu),
                                stage="compaction")
    mixtures = [random_mixture(scene, s) for s in seeds]
    position = np.stack([m[0] for m in mixtures])
    box = np.stack([[m[1], m[1]] for m in mixtures])
    eng = engine.engine_for(scene, "isotropic", compaction=True, chunk_length=chunk_length,
                            devices=devices, frictionless=scene.compaction_friction == 0)
    # the lists sized once for the stage's densest state (cells, pair buffers)
    area = np.pi * min(np.sum(r**2) for r in scene.batch_radii(seeds))  # the smallest cell
    min_side = float(np.sqrt(area / DENSEST_PACKING))
    density = float(np.max(box[:, 0] * box[:, 1])) / min_side**2
    state = engine.init_batch(eng, position, np.zeros_like(position),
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
            state, steps = loop.run_until(eng, state, preload, scene.compaction_max_steps,
                                            stage="compaction", on_chunk=on_chunk,
                                            progress=bar)
            state = state.set(done=np.zeros(b, bool))
        state, steps = loop.run_until(eng, state, params, scene.compaction_max_steps,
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
        raise engine.DEMError(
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
    raise engine.DEMError(
        f"compaction: mean indentation {measured:.4g} of the mean radius after "
        f"{max_iterations} compactions, target {indentation:.4g} (tolerance {tolerance:.0%})",
        quantity="indentation", value=measured)
