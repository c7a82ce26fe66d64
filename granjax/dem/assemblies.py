"""A batch of assemblies (:class:`Assemblies`), and a batch from given packings: the recipe
written once.

:func:`assemble` turns host arrays (fractional positions, cells, velocities, spins, per-assembly
values) into :class:`~granjax.dem.Assemblies`: the per-assembly parameters
(:func:`granjax.dem.make_params`), the memoised engine, a state with its neighbor lists and
its forces evaluated once at the given positions. :func:`from_snapshots` (granjax snapshots,
untilted or tilted), :func:`from_lammps_data` (LAMMPS data files) and :func:`from_files` (either,
by suffix: what ``granjax shear --initial`` reads) use it; so do the packings of
:mod:`granjax.packings` and the LAMMPS import of :mod:`granjax.dem.lammps`.

Contact springs start at zero (neither format carries them); a packing at rest is then the
state it describes (see :mod:`granjax.dem.lammps`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import jax
import numpy as np

from granjax.dem import engine, neighbors
from granjax.dem.integrator import DEMState
from granjax.dem.scene import Scene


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
      rolling_friction: (B,) shear-stage rolling-resistance coefficient mu_r (None: the
        scene's; a rolling part is compiled where any is > 0).
      modulus, poisson_ratio: (B,) the Hertz law's E (kn / d_small) and nu of each assembly
        (None: the scene's; a scene of the linear law has no modulus).
      rolling_stiffness: (B,) k_r / kn of each assembly's rolling spring (None: the scene's
        ``rolling_stiffness_ratio``).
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
    rolling_friction: np.ndarray | None = None
    modulus: np.ndarray | None = None
    poisson_ratio: np.ndarray | None = None
    rolling_stiffness: np.ndarray | None = None

    def __post_init__(self):
        b = len(self.seeds)
        for name, default in (("pressure", self.scene.pressure),
                              ("damping", self.scene.damping_ratio),
                              ("tangential_damping", self.scene.tangential_damping),
                              ("rolling_friction", self.scene.rolling_friction)):
            v = engine.per_assembly(name, getattr(self, name), default, b)
            low_ok = v > 0 if name == "pressure" else v >= 0
            if not np.all(np.isfinite(v) & low_ok):
                raise ValueError(f"Assemblies: {name} = {v.tolist()} is out of range (allowed: "
                                 f"{'> 0' if name == 'pressure' else '>= 0'})")
            object.__setattr__(self, name, v)
        for name, field in engine.LAW_CONSTANTS.items():
            default = getattr(self.scene, field)
            if default is None and getattr(self, name) is None:
                continue  # no modulus without the Hertz law
            own = engine.law_scenes(self.scene, b, **{name: getattr(self, name)})
            object.__setattr__(self, name, np.array([getattr(sc, field) for sc in own]))

    def loading(self) -> dict:
        """The per-assembly keyword arguments of :func:`granjax.dem.make_params` (B,) each:
        friction, normal_stiffness, stiffness_ratio, seeds, pressure, damping,
        tangential_damping, rolling_friction, modulus, poisson_ratio, rolling_stiffness."""
        return {"friction": self.friction, "normal_stiffness": self.normal_stiffness,
                "stiffness_ratio": self.stiffness_ratio, "seeds": self.seeds,
                "pressure": self.pressure, "damping": self.damping,
                "tangential_damping": self.tangential_damping,
                "rolling_friction": self.rolling_friction, "modulus": self.modulus,
                "poisson_ratio": self.poisson_ratio,
                "rolling_stiffness": self.rolling_stiffness}

    @property
    def rolling(self) -> bool:
        """Whether the shear stage compiles a rolling part (some mu_r > 0)."""
        return bool(np.any(self.rolling_friction > 0))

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
                          self.pressure[idx], self.damping[idx], self.tangential_damping[idx],
                          self.rolling_friction[idx],
                          *(None if getattr(self, k) is None else getattr(self, k)[idx]
                            for k in engine.LAW_CONSTANTS))

    def with_friction(self, friction) -> Assemblies:
        """The same packings with new shear-stage friction coefficients (a friction sweep)."""
        mu = engine.per_assembly("friction", friction, self.scene.friction, self.size)
        if np.any(mu < 0):
            raise ValueError(f"friction must be >= 0, got {mu.tolist()}")
        return dataclasses.replace(self, friction=mu)

    def with_scene(self, scene: Scene) -> Assemblies:
        """The same packings run under ``scene`` (another increment, time step, damping,
        law ...; the disks must be the same). The per-assembly pressure, damping,
        tangential damping and rolling friction that are the old scene's for every assembly
        become the new scene's; values given per assembly are kept, as are friction, kn and
        kt/kn.

        Raises:
          ValueError: ``scene`` has other disks (sizes or number) than the packings.
        """
        if scene == self.scene:
            return self
        if not np.array_equal(scene.batch_radii(self.seeds), self.radii()):
            raise ValueError("Assemblies.with_scene: the scene's disks differ from the "
                             "packings' (allowed: a scene of the same sizes and number)")
        changed = {}
        for name, field in (("pressure", "pressure"), ("damping", "damping_ratio"),
                            ("tangential_damping", "tangential_damping"),
                            ("rolling_friction", "rolling_friction"),
                            *engine.LAW_CONSTANTS.items()):
            v = getattr(self, name)
            if v is None or np.all(v == getattr(self.scene, field)):
                new = getattr(scene, field)
                changed[name] = None if new is None else np.full(self.size, float(new))
        return dataclasses.replace(self, scene=scene, **changed)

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


def scene_for_radii(radius, base: Scene | None = None) -> Scene:
    """``base`` (default: the paper's Scene) with the disks of ``radius`` (N,): one or two
    sizes give the bidisperse form, more (or a polydisperse ``base``) a discrete size
    distribution of every distinct diameter in its number fraction. The scene's
    :meth:`~granjax.dem.Scene.radii` are ``radius`` sorted ascending, bit for bit."""
    base = Scene() if base is None else base
    sizes, counts = np.unique(2 * np.asarray(radius, np.float64), return_counts=True)
    n = int(counts.sum())
    if sizes.size > 2 or base.polydisperse:
        return dataclasses.replace(base, diameters=tuple(sizes.tolist()),
                                   fractions=tuple((counts / n).tolist()), disks=n,
                                   size_distribution="discrete", size_spread=0.0)
    d_small, d_large = float(sizes[0]), float(sizes[-1])
    n_small = int(counts[0])
    if sizes.size == 1:
        return dataclasses.replace(base, n_small=n_small, n_large=0, d_small=d_small,
                                   d_large=max(d_small, base.d_large))
    return dataclasses.replace(base, n_small=n_small, n_large=n - n_small,
                               d_small=d_small, d_large=d_large)


def assemble(scene: Scene, position, box, *, seeds: Sequence[int] | None = None,
             velocity=None, spin=None, tilt=None, friction=None, normal_stiffness=None,
             stiffness_ratio=None, pressure=None, damping=None, tangential_damping=None,
             compaction_steps=None, rolling_friction=None, modulus=None, poisson_ratio=None,
             rolling_stiffness=None) -> Assemblies:
    """A batch at given packings.

    Args:
      scene: the scene (its disks are every assembly's: ``scene.batch_radii(seeds)``).
      position: (B, N, 2) fractional coordinates; box: (B, 2) side lengths.
      seeds: (B,) the assemblies' seeds (default 0 .. B-1).
      velocity: (B, N, 2) peculiar velocities (default 0); spin: (B, N) (default 0).
      tilt: (B,) cell tilts t of H = [[Lx, t], [0, Ly]] (default: untilted cells).
      friction, normal_stiffness, stiffness_ratio, pressure, damping: per-assembly values
        (one, or (B,); default the scene's), as are tangential_damping, rolling_friction,
        modulus, poisson_ratio and rolling_stiffness.
      compaction_steps: (B,) recorded as such (default -1: unknown).

    Returns:
      :class:`Assemblies`, forces evaluated at the given positions, springs zero.
    """
    position = np.asarray(position, np.float64)
    if position.ndim != 3 or position.shape[2] != 2:
        raise ValueError(f"assemble: position of shape {position.shape} is out of range "
                         "(allowed: (B, N, 2) fractional)")
    b = position.shape[0]
    box = np.broadcast_to(np.asarray(box, np.float64), (b, 2))
    seeds = tuple(range(b)) if seeds is None else tuple(int(s) for s in seeds)
    if len(seeds) != b:
        raise ValueError(f"assemble: {len(seeds)} seeds for {b} assemblies")
    values = {name: engine.per_assembly(name, v, getattr(scene, attr), b)
              for name, v, attr in (("friction", friction, "friction"),
                                    ("normal_stiffness", normal_stiffness, "normal_stiffness"),
                                    ("stiffness_ratio", stiffness_ratio, "stiffness_ratio"))}
    steps = np.full(b, -1, np.int64) if compaction_steps is None else np.asarray(
        compaction_steps, np.int64)
    loading = Assemblies(scene, seeds, None, values["friction"], values["normal_stiffness"],
                         values["stiffness_ratio"], steps, pressure, damping,
                         tangential_damping, rolling_friction, modulus, poisson_ratio,
                         rolling_stiffness)
    params = engine.make_params(scene, **loading.loading(), stage="shear")
    tilted = tilt is not None and np.any(np.asarray(tilt) != 0)
    eng = engine.engine_for(scene, "simple_shear" if tilted else "biaxial",
                            rolling=loading.rolling)
    velocity = np.zeros_like(position) if velocity is None else np.asarray(velocity)
    spin = np.zeros(position.shape[:2]) if spin is None else np.asarray(spin)
    kw = {}
    if tilted:
        t = np.asarray(tilt, np.float64)
        kw = {"tilt": t, "tilt_ratio": float(np.max(np.abs(t) / box[:, 1]))}
    state = engine.init_batch(eng, position - np.floor(position), velocity, spin, box, params,
                              **kw)
    return dataclasses.replace(loading, state=state)


def _read_snapshot(path: Path):
    with np.load(path, allow_pickle=False) as z:
        h = np.asarray(z["box"], np.float64)
        x = np.asarray(z["positions"], np.float64)
        radii = np.asarray(z["radii"], np.float64)
        meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
        velocity = np.asarray(z["velocities"], np.float64) if "velocities" in z.files else None
    if h.shape != (2, 2) or h[1, 0] != 0:
        raise ValueError(f"{path}: box {h.tolist()} is out of range (allowed: an upper "
                         "triangular cell [[Lx, t], [0, Ly]])")
    frac = np.linalg.solve(h, x.T).T
    return frac, radii, np.array([h[0, 0], h[1, 1]]), float(h[0, 1]), velocity, meta


def from_snapshots(paths: Sequence, scene: Scene | None = None, *, base: Scene | None = None,
                   **values) -> Assemblies:
    """A batch at granjax snapshots (one per assembly; untilted or tilted cells), in each
    file's particle order.

    Args:
      paths: the ``.npz`` snapshots, all of the same disks (radii).
      scene: the scene (default: :func:`scene_for_radii` of the first file's radii over
        ``base``, default the paper's scene); its radii must be the files'.
      values: per-assembly values for :func:`assemble` (friction ... tangential_damping);
        friction, normal stiffness and stiffness ratio default to the snapshots' own.

    Raises:
      ValueError: no file, files of different disks, or radii other than the scene's.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("from_snapshots: paths is empty (allowed: one snapshot per assembly)")
    read = [_read_snapshot(p) for p in paths]
    if scene is None:
        scene = scene_for_radii(read[0][1], base)
    want = scene.radii()
    for p, r in zip(paths, read, strict=True):
        if r[1].shape != want.shape or not np.array_equal(np.sort(r[1]), want):
            raise ValueError(f"from_snapshots: {p}: radii differ from the scene's (allowed: "
                             "the same disks in every file)")
    pos = np.stack([r[0][np.argsort(r[1], kind="stable")] for r in read])
    vel = None
    if all(r[4] is not None for r in read):
        vel = np.stack([r[4][np.argsort(r[1], kind="stable")] for r in read])
    metas = [r[5] for r in read]
    for key, meta_key in (("friction", "friction"), ("normal_stiffness", "normal_stiffness")):
        if values.get(key) is None and all(meta_key in m for m in metas):
            values[key] = [m[meta_key] for m in metas]
    if values.get("stiffness_ratio") is None and all(
            "tangential_stiffness" in m and "normal_stiffness" in m for m in metas):
        values["stiffness_ratio"] = [m["tangential_stiffness"] / m["normal_stiffness"]
                                     for m in metas]
    tilts = np.array([r[3] for r in read])
    return assemble(scene, pos, np.stack([r[2] for r in read]), velocity=vel,
                    tilt=tilts if np.any(tilts != 0) else None,
                    seeds=[int(m.get("seed", k)) for k, m in enumerate(metas)], **values)


def from_lammps_data(paths: Sequence, scene: Scene | None = None, *, base: Scene | None = None,
                     **values) -> Assemblies:
    """A batch at LAMMPS data files (atom_style sphere, orthogonal periodic boxes), one per
    assembly, in granjax's particle order (disks sorted by diameter, stable in the id);
    velocities and spins from their ``Velocities`` sections.

    Args:
      paths: the data files, all of the same disks.
      scene: the scene (default: :func:`scene_for_radii` of the first file's radii over
        ``base``).
      values: per-assembly values for :func:`assemble`.
    """
    from granjax.lammps import read_state_data_file

    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("from_lammps_data: paths is empty (allowed: one file per assembly)")
    states = [read_state_data_file(p) for p in paths]
    if scene is None:
        scene = scene_for_radii(states[0].radius, base)
    want = scene.radii()
    for p, st in zip(paths, states, strict=True):
        if st.radius.shape != want.shape or not np.array_equal(st.radius, want):
            raise ValueError(f"from_lammps_data: {p}: the disks differ from the scene's "
                             "(allowed: the same disks in every file)")
    return assemble(scene, np.stack([s.position for s in states]),
                    np.stack([s.box for s in states]),
                    velocity=np.stack([s.velocity for s in states]),
                    spin=np.stack([s.spin for s in states]), **values)


def from_files(paths: Sequence, scene: Scene | None = None, *, base: Scene | None = None,
               **values) -> Assemblies:
    """:func:`from_snapshots` for ``.npz`` files, :func:`from_lammps_data` for any other
    (``granjax shear --initial``); all files of one kind. Without ``scene``, the scene is
    ``base`` (default the paper's) with the first file's disks."""
    paths = [Path(p) for p in paths]
    kinds = {p.suffix == ".npz" for p in paths}
    if len(kinds) > 1:
        raise ValueError("from_files: paths mix snapshots (.npz) and LAMMPS data files "
                         "(allowed: one kind)")
    if kinds == {True}:
        return from_snapshots(paths, scene, base=base, **values)
    return from_lammps_data(paths, scene, base=base, **values)
