"""The scene: a frozen configuration whose defaults are the paper's (Kuhn, "Simulation methods").

Units: lengths in small-disk diameters, stiffness in ``normal_stiffness`` (kn), mass from the
areal density. 2D stress is force per length, so ``pressure`` is given as p / kn
(dimensionless); time is measured in :math:`t_c = \\sqrt{m_{min} / k_n}`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence

import numpy as np

#: The strictest plausible explicit-integration bound, as a multiple of t_c = sqrt(m_min / k):
#: the rotational mode of a small disk with six contacts (rotational stiffness 6 k r^2,
#: inertia m r^2 / 2) has omega^2 = 12 k / m, and velocity Verlet needs dt < 2 / omega.
STABILITY_LIMIT: float = 2.0 / math.sqrt(12.0)
#: The largest dt_ratio whose critical-state statistics were not measurably biased (the
#: speed-accuracy study, results/speed_accuracy: at the paper increment's I = 9.2e-4, dt 0.2 t_c
#: agrees with dt 0.1 within the errors, dt 0.4 t_c shifts n̄ by +0.22 although it is
#: stable).
#: Above it the DEM warns (:class:`TimeStepBiasWarning`); it does not refuse.
ACCURACY_LIMIT: float = 0.2
#: The normal contact laws a scene may choose (:attr:`Scene.law`; :mod:`granjax.dem.contact`).
LAWS: tuple[str, ...] = ("linear", "hertz")
#: The tangential laws (:attr:`Scene.tangential_law`): Cundall-Strack's linear spring, or
#: Mindlin's (its stiffness from the Hertz contact; with ``law="hertz"`` only).
TANGENTIAL_LAWS: tuple[str, ...] = ("linear", "mindlin")
#: A user's own law parts by name (:func:`granjax.dem.contact.register_law`): a scene may name
#: a registered normal part as its ``law`` and a tangential one as its ``tangential_law``.
USER_LAWS: dict = {}


class TimeStepBiasWarning(UserWarning):
    """A time step below the stability limit but above :data:`ACCURACY_LIMIT`: the run is
    stable, its statistics are biased (a time-step error, not an inertial one)."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """A DEM scene: disks, contact law, stress level, protocol. Defaults = the paper.

    The disks are given in one of two forms. The bidisperse form (the paper's):
    ``n_small`` disks of diameter ``d_small`` and ``n_large`` of ``d_large``. The size
    distribution form: ``diameters`` with ``size_distribution`` "discrete" (any number of
    sizes, ``fractions`` their number fractions, ``disks`` disks in all) or a continuous
    distribution ("uniform" in diameter between ``diameters = (d_min, d_max)``, or
    "lognormal" with median sqrt(d_min d_max) and spread ``size_spread`` truncated to
    that range), sampled per assembly: the assembly of seed s draws its ``disks`` diameters
    from (``size_seed``, s) (:meth:`radii`), so the assemblies of a batch hold different
    samples of the one distribution, and the same seed the same sample. In the second form
    ``n_small`` / ``d_small`` become the count and diameter of the smallest size,
    ``n_large`` the rest and ``d_large`` the largest diameter (a continuous distribution:
    ``d_small``, ``d_large`` = (d_min, d_max), the range that sets the time unit and the
    cutoff for every sample, ``n_small`` 0 and ``n_large`` = ``disks``; read-only: set
    ``diameters``). :meth:`radii` orders the disks by diameter, smallest first, in both
    forms.

    Attributes:
      n_small: number of small disks (468 in the paper).
      n_large: number of large disks (208).
      d_small: small diameter (1.0, the length unit).
      d_large: large diameter (1.5).
      diameters: the sizes of the size distribution form, length units (None: the bidisperse
        form); for "discrete" distinct sizes > 0 in any order, for "uniform" and
        "lognormal" the range (d_min, d_max).
      fractions: number fractions of ``diameters`` ("discrete"; each > 0, summing to 1
        within 1e-6); None for a continuous distribution.
      disks: disks per assembly in the size distribution form (None there: 676, the
        paper's); None in the bidisperse form (``n_small + n_large``).
      size_distribution: "discrete", "uniform" or "lognormal" (size distribution form).
      size_spread: the lognormal's standard deviation of ln d (> 0; "lognormal" only).
      size_seed: the seed of a continuous distribution's samples (an integer >= 0), mixed
        with each assembly's seed.
      friction: Coulomb coefficient mu during shearing (0.5).
      normal_stiffness: kn, force per length (1.0; the stress unit).
      stiffness_ratio: kt / kn (1.0).
      damping_ratio: normal contact damping ratio zeta_n (c_n = 2 zeta_n sqrt(m_eff kn)).
        Default 0.37: the LAMMPS peer's gamma_n = 1 gives 0.31 (small-small), 0.37 (mixed),
        0.47 (large-large).
      tangential_damping: tangential damping ratio as a fraction of zeta_n (0.5 = the peer's
        gamma_t = gamma_n / 2).
      shear_drag: rate gamma (per t_c) of a global, mass-proportional viscous drag in the
        shear stage: force -gamma m v on every disk's peculiar (non-affine) velocity and
        torque -gamma I omega on its spin, applied as the factor exp(-gamma dt) per step
        (Cundall & Strack's global damping; 0, the default and the LAMMPS peer's: contact
        dashpots only, so a rattler with no contact is never damped).
      density: mass per area of the disks (1.0).
      inertia_factor: rotational inertia of each disk in units of the solid disk's m r^2 / 2
        (1.0; the paper and the peer model solid disks).
      pressure: target mean stress p / kn (2e-4), held in compaction and in shearing.
      increment: compressive engineering strain -d eps11 per step (1e-6).
      strain: final strain of the biaxial stage (0.25).
      snapshot_strains: strains at which snapshots are written (0 = the compacted state).
      dt_ratio: time step in t_c = sqrt(m_min / kn). Default 0.1: twice the LAMMPS peer's
        0.05, still 5.8 times below :data:`STABILITY_LIMIT`; at the paper's increment it gives
        the inertial number I = 9e-4 < 1e-3 (DESIGN.md asks for I below 1e-3).
      servo_gain: shear-stage servo on Ly (the peer's ks = 10 gives 1.8e-3 per t_c).
      servo_max_rate: cap on the servo's |dLy/Ly| per step beyond the isochoric feed-forward.
      servo_time: time constant of the servos' first-order filter, in t_c (1.0).
      compaction_friction: mu during isotropic compaction (0: the peer's frictionless stage).
      initial_packing_fraction: area fraction of the random sparse mixture (0.45, the peer's).
      compaction_gain: isotropic servo gain, dL/L per t_c per unit relative stress error
        (the peer's kc = 2 /(time pressure) at p = 2e-4 kn is 3.5e-4 per t_c).
      compaction_max_rate: cap on |dL/L| per step during compaction (2e-5, the peer's).
      pressure_tolerance: compaction stops when |p / p_target - 1| < this ...
      kinetic_tolerance: ... and kinetic energy per disk < this (in kn d_small^2).
      compaction_max_steps: compaction fails loudly past this many steps.
      compaction_dt_ratio: time step of the compaction stage in t_c (None: ``dt_ratio``).
        Compaction is frictionless by default and its end state is a packing at rest, not
        a flow, so it may take a larger step than the measurements.
      compaction_drag: viscous drag rate gamma (per t_c) on every disk's velocity during
        the last phase of compaction (after the preload, if any; 0: none, the LAMMPS peer's
        stage): it removes the kinetic energy that contact damping alone leaves (rattlers,
        soft modes), so the packing comes to rest sooner. During the preload it would slow
        the rearrangements that jam the packing. With compaction friction it acts on the
        spins too, in every phase: a rattler's spin has no other damping.
      compaction_free_rate: cap on the isotropic servo's |dL/L| per step while p < p0 / 2
        (0: ``compaction_max_rate`` throughout, the peer's): the sparse mixture is
        compressed fast until a load-bearing network forms.
      compaction_preload: the packing is first brought to this multiple of p0 (to 1 % and a
        kinetic energy per disk 100 x the final tolerance), then unloaded to p0 (1: straight
        to p0, the peer's). Near p0 a freshly jammed frictionless packing creeps for tens of
        thousands of steps; compacted deeper, its rearrangements end sooner, and unloading
        is nearly elastic.
      skin: neighbor-list skin (0.2 d_small, the peer's).
      overlap_limit: the run stops if an overlap exceeds this fraction of the smaller radius.
      affine_contact_velocity: the contacts' relative velocity includes the cell's affine
        velocity (True, the exact rate of the branch vector: for a contact across the
        boundary this is the image's affine velocity dH/dt k). False reproduces LAMMPS's
        ``fix deform ... remap x``, whose dashpots and springs see peculiar velocities only
        (for cross-checks with the peer).
      dtype: "float64" (default) or "float32".
      law: the normal contact law, "linear" (default: f_n = kn delta) or "hertz" (f_n =
        (4/3) E* sqrt(R*) delta^(3/2), :mod:`granjax.dem.contact`); the tangential spring is
        Cundall-Strack's kt = stiffness_ratio kn in both, and kn stays the unit of stress
        and of the time unit t_c.
      modulus: the Hertz law's Young's modulus E of the disks, in kn / d_small (force per
        length^2; None for the linear law, > 0 for the Hertz law).
      poisson_ratio: the Hertz law's nu, in (-1, 0.5): E* = E / (2 (1 - nu^2)).
      tangential_law: "linear" (default: Cundall-Strack's kt = stiffness_ratio kn) or
        "mindlin" (with the Hertz law: k_t = 8 G* sqrt(R* delta), G* = E / (4 (2 - nu) (1 +
        nu)); ``stiffness_ratio`` is then not used).
      contact_point_torque: the tangential force turns each disk with the lever arm to the
        contact point, r - delta / 2, as LAMMPS's ``pair granular`` does (False, default: r,
        as ``gran/hooke/history`` and the paper). For cross-checks: the two differ by
        delta / (2 r), ~1e-4 at the paper's p0.
      rolling_friction: the rolling-resistance coefficient mu_r of the shear stage (>= 0,
        dimensionless; the rolling moment is capped at mu_r R* f_n, R* = r_i r_j / (r_i +
        r_j)): every assembly's unless given per assembly. 0 (default): no rolling part
        (none compiled where every assembly's is 0). Compaction runs without one.
      rolling_stiffness_ratio: k_r / kn of the rolling spring (> 0; 1.0).
      rolling_damping: the rolling dashpot's damping ratio as a fraction of zeta_n (>= 0;
        0.5, as the tangential one): c_r = 2 zeta_r sqrt(m_eff k_r).
    """

    n_small: int = 468
    n_large: int = 208
    d_small: float = 1.0
    d_large: float = 1.5
    diameters: tuple[float, ...] | None = None
    fractions: tuple[float, ...] | None = None
    disks: int | None = None
    size_distribution: str = "discrete"
    size_spread: float = 0.0
    size_seed: int = 0
    friction: float = 0.5
    normal_stiffness: float = 1.0
    stiffness_ratio: float = 1.0
    damping_ratio: float = 0.37
    tangential_damping: float = 0.5
    shear_drag: float = 0.0
    density: float = 1.0
    inertia_factor: float = 1.0
    pressure: float = 2e-4
    increment: float = 1e-6
    strain: float = 0.25
    snapshot_strains: tuple[float, ...] = (0.16, 0.18, 0.20, 0.225, 0.25)
    dt_ratio: float = 0.1
    servo_gain: float = 1.8e-3
    servo_max_rate: float = 1e-4
    servo_time: float = 1.0
    compaction_friction: float = 0.0
    initial_packing_fraction: float = 0.45
    compaction_gain: float = 3.5e-4
    compaction_max_rate: float = 2e-5
    pressure_tolerance: float = 1e-3
    kinetic_tolerance: float = 1e-11
    compaction_max_steps: int = 2_000_000
    compaction_dt_ratio: float | None = 0.2
    compaction_drag: float = 0.02
    compaction_free_rate: float = 2e-4
    compaction_preload: float = 3.0
    skin: float = 0.2
    overlap_limit: float = 0.05
    affine_contact_velocity: bool = True
    dtype: str = "float64"
    law: str = "linear"
    modulus: float | None = None
    poisson_ratio: float = 0.3
    tangential_law: str = "linear"
    contact_point_torque: bool = False
    rolling_friction: float = 0.0
    rolling_stiffness_ratio: float = 1.0
    rolling_damping: float = 0.5

    def __post_init__(self):
        snaps = tuple(float(s) for s in self.snapshot_strains)
        object.__setattr__(self, "snapshot_strains", snaps)
        if self.diameters is None:
            self._check_bidisperse()
        else:
            self._check_distribution()
        _check(self.friction >= 0, "friction", self.friction, ">= 0")
        _check(self.compaction_friction >= 0, "compaction_friction", self.compaction_friction,
               ">= 0")
        _check(self.normal_stiffness > 0, "normal_stiffness", self.normal_stiffness, "> 0")
        _check(self.stiffness_ratio > 0, "stiffness_ratio", self.stiffness_ratio, "> 0")
        _check(self.density > 0, "density", self.density, "> 0")
        _check(0 < self.pressure < 0.05, "pressure", self.pressure, "0 < p/kn < 0.05")
        _check(self.increment > 0, "increment", self.increment, "> 0")
        # a biaxial stage's engineering strain stays below 0.9 (granjax.dem.Biaxial checks);
        # a shear strain may be any
        _check(0 < self.strain < 100, "strain", self.strain, "0 < strain < 100")
        for s in self.snapshot_strains:
            _check(0 <= s <= self.strain + 1e-12, "snapshot_strains", s,
                   f"0 <= s <= strain ({self.strain})")
        _check(self.dt_ratio > 0, "dt_ratio", self.dt_ratio, "> 0")
        _check(self.damping_ratio >= 0, "damping_ratio", self.damping_ratio, ">= 0")
        _check(self.inertia_factor > 0, "inertia_factor", self.inertia_factor, "> 0")
        _check(self.tangential_damping >= 0, "tangential_damping", self.tangential_damping, ">= 0")
        _check(math.isfinite(self.shear_drag) and self.shear_drag >= 0, "shear_drag",
               self.shear_drag, "finite and >= 0 (per t_c)")
        _check(0.05 <= self.initial_packing_fraction <= 0.52, "initial_packing_fraction",
               self.initial_packing_fraction,
               "0.05 .. 0.52 (random sequential addition jams near 0.55)")
        _check(self.skin > 0, "skin", self.skin, "> 0")
        _check(self.servo_time > 0, "servo_time", self.servo_time, "> 0")
        _check(0 < self.overlap_limit < 1, "overlap_limit", self.overlap_limit, "0 < x < 1")
        _check(self.dtype in ("float64", "float32"), "dtype", self.dtype, "float64 or float32")
        _check(self.compaction_dt_ratio is None or self.compaction_dt_ratio > 0,
               "compaction_dt_ratio", self.compaction_dt_ratio, "> 0 or None")
        _check(self.compaction_drag >= 0, "compaction_drag", self.compaction_drag, ">= 0")
        _check(self.compaction_free_rate >= 0, "compaction_free_rate",
               self.compaction_free_rate, ">= 0")
        _check(self.compaction_preload >= 1, "compaction_preload", self.compaction_preload,
               ">= 1")
        normal = [k for k, v in USER_LAWS.items() if v.kind == "normal"]
        _check(self.law in LAWS or self.law in normal, "law", self.law,
               " or ".join(map(repr, LAWS)) + ", or a normal part registered by "
               "granjax.dem.contact.register_law" + (f" ({normal})" if normal else ""))
        if self.law == "hertz":
            _check(self.modulus is not None and math.isfinite(self.modulus)
                   and self.modulus > 0, "modulus", self.modulus,
                   "> 0 (in kn / d_small) for the Hertz law")
        else:
            _check(self.modulus is None, "modulus", self.modulus,
                   "None for the linear law (its stiffness is normal_stiffness)")
        _check(math.isfinite(self.poisson_ratio) and -1 < self.poisson_ratio < 0.5,
               "poisson_ratio", self.poisson_ratio, "-1 < nu < 0.5")
        tangential = [k for k, v in USER_LAWS.items() if v.kind == "tangential"]
        _check(self.tangential_law in TANGENTIAL_LAWS or self.tangential_law in tangential,
               "tangential_law", self.tangential_law,
               " or ".join(map(repr, TANGENTIAL_LAWS)) + ", or a tangential part registered "
               "by granjax.dem.contact.register_law" + (f" ({tangential})" if tangential
                                                         else ""))
        _check(self.tangential_law != "mindlin" or self.law == "hertz", "tangential_law",
               self.tangential_law, "'mindlin' with law='hertz' only (its stiffness is the "
               "Hertz contact's)")
        _check(math.isfinite(self.rolling_friction) and self.rolling_friction >= 0,
               "rolling_friction", self.rolling_friction, ">= 0 (0: no rolling part)")
        _check(math.isfinite(self.rolling_stiffness_ratio) and self.rolling_stiffness_ratio > 0,
               "rolling_stiffness_ratio", self.rolling_stiffness_ratio, "> 0 (k_r / kn)")
        _check(math.isfinite(self.rolling_damping) and self.rolling_damping >= 0,
               "rolling_damping", self.rolling_damping, ">= 0 (a fraction of zeta_n)")

    def _check_bidisperse(self) -> None:
        _check(self.fractions is None, "fractions", self.fractions,
               "None without diameters (give diameters and fractions together)")
        _check(self.size_distribution == "discrete", "size_distribution",
               self.size_distribution, "'discrete' without diameters")
        _check(self.size_spread == 0, "size_spread", self.size_spread, "0 without diameters")
        _check(self.n_small >= 0 and self.n_large >= 0, "n_small/n_large",
               (self.n_small, self.n_large), ">= 0")
        _check(self.n_disks >= 2, "disks", self.n_disks, ">= 2")
        _check(0 < self.d_small <= self.d_large, "d_small/d_large", (self.d_small, self.d_large),
               "0 < d_small <= d_large")
        _check(self.disks is None, "disks", self.disks,
               "None without diameters (the bidisperse form counts n_small + n_large)")

    def _check_distribution(self) -> None:
        kind = self.size_distribution
        _check(kind in SIZE_DISTRIBUTIONS, "size_distribution", kind,
               " or ".join(map(repr, SIZE_DISTRIBUTIONS)))
        d = _floats(self.diameters, "diameters")
        object.__setattr__(self, "diameters", d)
        _check(len(d) >= 1 and all(math.isfinite(x) and x > 0 for x in d), "diameters", d,
               "one or more finite diameters > 0")
        disks = 676 if self.disks is None else self.disks
        _check(isinstance(disks, (int, np.integer)) and disks >= 2, "disks", disks,
               "an integer >= 2")
        object.__setattr__(self, "disks", int(disks))
        if kind == "discrete":
            _check(self.fractions is not None, "fractions", None,
                   f"{len(d)} number fractions, one per diameter")
            f = _floats(self.fractions, "fractions")
            object.__setattr__(self, "fractions", f)
            _check(len(f) == len(d), "fractions", f, f"{len(d)} values, one per diameter")
            _check(len(set(d)) == len(d), "diameters", d, "distinct sizes")
            _check(all(math.isfinite(x) and 0 < x <= 1 for x in f), "fractions", f,
                   "each in (0, 1]")
            _check(abs(sum(f) - 1) <= 1e-6, "fractions", f, "summing to 1 within 1e-6")
            counts = _class_counts(f, self.disks)
            empty = [x for x, c in zip(d, counts, strict=True) if c == 0]
            _check(not empty, "fractions", f, f"enough for one of {self.disks} disks of each "
                   f"size (diameter {empty[0] if empty else ''} gets none)")
            _check(self.size_spread == 0, "size_spread", self.size_spread,
                   "0 for a discrete distribution")
        else:
            _check(self.fractions is None, "fractions", self.fractions,
                   f"None for a {kind} distribution")
            _check(len(d) == 2 and d[0] < d[1], "diameters", d,
                   f"(d_min, d_max) with d_min < d_max for a {kind} distribution")
            if kind == "lognormal":
                _check(math.isfinite(self.size_spread) and self.size_spread > 0, "size_spread",
                       self.size_spread, "> 0 for a lognormal distribution")
            else:
                _check(self.size_spread == 0, "size_spread", self.size_spread,
                       "0 for a uniform distribution")
        _check(isinstance(self.size_seed, (int, np.integer)) and self.size_seed >= 0,
               "size_seed", self.size_seed, "an integer >= 0")
        if kind == "discrete":
            radius = self.radii()
            small = int(np.sum(radius == radius[0]))
            d_small, d_large = float(2 * radius[0]), float(2 * radius[-1])
        else:
            small, (d_small, d_large) = 0, d
        object.__setattr__(self, "n_small", small)
        object.__setattr__(self, "n_large", self.disks - small)
        object.__setattr__(self, "d_small", d_small)
        object.__setattr__(self, "d_large", d_large)

    def with_compaction(self, protocol: str) -> Scene:
        """The same scene with the compaction protocol ``protocol`` of
        :data:`COMPACTION_PROTOCOLS` ("fast": the default; "peer": the LAMMPS peer's, dt
        ``dt_ratio``, no drag, the servo's cap throughout)."""
        if protocol not in COMPACTION_PROTOCOLS:
            raise ValueError(f"Scene: compaction protocol = {protocol!r} is not one of "
                             f"{tuple(COMPACTION_PROTOCOLS)}")
        return dataclasses.replace(self, **COMPACTION_PROTOCOLS[protocol])

    def compaction_time_step(self) -> float:
        """The compaction stage's time step in t_c: ``compaction_dt_ratio`` (None:
        ``dt_ratio``), at most 0.9 times :meth:`stability_limit` (a cap that only a stiffer
        law than the linear one reaches: the Hertz law's at its overlap limit; the fast
        protocol's 0.2 t_c is far below the linear law's 0.577)."""
        dt = self.dt_ratio if self.compaction_dt_ratio is None else self.compaction_dt_ratio
        if self.law == "linear":
            return dt
        return min(dt, 0.9 * self.stability_limit(rolling=False))

    # -- derived quantities -------------------------------------------------------------------
    @property
    def n_disks(self) -> int:
        """Disks per assembly."""
        return self.n_small + self.n_large if self.diameters is None else self.disks

    @property
    def polydisperse(self) -> bool:
        """True for the size distribution form (``diameters`` given)."""
        return self.diameters is not None

    def with_disks(self, n: int) -> Scene:
        """The same scene with ``n`` disks, the number fractions kept (468:208 in the paper's
        bidisperse form; ``fractions`` or the continuous distribution in the other)."""
        _check(int(n) >= 2, "disks", n, ">= 2")
        if self.polydisperse:
            return dataclasses.replace(self, disks=int(n))
        total = self.n_small + self.n_large
        n_small = int(round(n * self.n_small / total)) if total else int(n)
        n_small = min(max(n_small, 0), int(n))
        return dataclasses.replace(self, n_small=n_small, n_large=int(n) - n_small)

    def radii(self, seed: int | None = None) -> np.ndarray:
        """(N,) float64 radii, length units, ordered by size: the smallest disks first.

        Bidisperse: the small disks, then the large. Discrete: floor(fraction x disks) disks
        of each diameter, one more for the largest remainders up to ``disks``. Both are the
        same for every assembly. Continuous: ``disks`` diameters drawn from the
        distribution, sorted; the assembly of seed ``seed`` draws them with numpy's
        generator seeded by the pair (``size_seed``, ``seed``) (a stream apart from the one
        that places its disks, :func:`granjax.dem.random_mixture`).

        Args:
          seed: an assembly's seed (an integer >= 0; the bidisperse and discrete forms
            ignore it), or None: the scene's nominal sample, drawn from ``size_seed`` alone
            (no assembly holds it; for a look at the distribution).
        """
        if not self.polydisperse:
            return np.concatenate([np.full(self.n_small, 0.5 * self.d_small),
                                   np.full(self.n_large, 0.5 * self.d_large)])
        if self.size_distribution == "discrete":
            order = np.argsort(self.diameters, kind="stable")
            d = np.asarray(self.diameters, np.float64)[order]
            counts = np.asarray(_class_counts(self.fractions, self.disks))[order]
            return 0.5 * np.repeat(d, counts)
        if seed is not None:
            _check(isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
                   and seed >= 0, "seed", seed, "an integer >= 0, or None")
        entropy = self.size_seed if seed is None else (self.size_seed, int(seed))
        return 0.5 * np.sort(_sample_diameters(self.size_distribution, self.diameters,
                                               self.size_spread, self.disks, entropy))

    def batch_radii(self, seeds: Sequence[int]) -> np.ndarray:
        """(B, N) float64 radii of the assemblies of ``seeds``, each row :meth:`radii` of
        its seed (every row the same but for a continuous distribution)."""
        return np.stack([self.radii(int(s)) for s in seeds])

    def size_classes(self, bins: int = 8, seed: int | Sequence[int] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """The disks' size distribution as classes for the entropy models
        (:func:`granjax.entropy.packing_prior`).

        Args:
          bins: number of equal-width diameter classes a continuous sample is binned into
            (>= 1; the discrete forms ignore it).
          seed: whose disks: an assembly's seed, a sequence of seeds (their disks pooled:
            a batch's distribution), or None (:meth:`radii`'s nominal sample).

        Returns:
          (k,) float diameters (length units; a class's mean diameter for a continuous
          sample) and (k,) float number fractions of the disks (summing to 1), ascending
          in diameter; the empty classes are left out.
        """
        _check(isinstance(bins, (int, np.integer)) and bins >= 1, "bins", bins,
               "an integer >= 1")
        if seed is None or isinstance(seed, (int, np.integer)):
            d = 2 * self.radii(seed)
        else:
            d = np.sort(2 * self.batch_radii(seed).reshape(-1))
        if self.polydisperse and self.size_distribution != "discrete":
            edges = np.linspace(d[0], d[-1], int(bins) + 1)
            cls = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, int(bins) - 1)
            counts = np.bincount(cls, minlength=int(bins))
            sums = np.bincount(cls, weights=d, minlength=int(bins))
            keep = counts > 0
            return sums[keep] / counts[keep], counts[keep] / d.size
        sizes, counts = np.unique(d, return_counts=True)
        return sizes, counts / d.size

    @property
    def cutoff(self) -> float:
        """Largest contact distance: the sum of the two largest radii (a continuous
        distribution: d_max, the largest its sample can hold)."""
        if self.polydisperse:
            if self.size_distribution != "discrete":
                return self.diameters[1]
            r = self.radii()
            return float(r[-1] + r[-2])
        return self.d_large if self.n_large >= 2 else (
            0.5 * (self.d_small + self.d_large) if self.n_large == 1 else self.d_small)

    @property
    def min_mass(self) -> float:
        """Mass of the smallest disk (sets the time unit t_c; a continuous distribution: of
        d_min, the smallest any assembly's sample can hold)."""
        d = self.d_small if self.n_small or self.polydisperse else self.d_large
        return self.density * math.pi * d * d / 4.0

    def time_unit(self, normal_stiffness: float | None = None) -> float:
        """t_c = sqrt(m_min / kn)."""
        kn = self.normal_stiffness if normal_stiffness is None else normal_stiffness
        return math.sqrt(self.min_mass / kn)

    def dt(self, normal_stiffness: float | None = None) -> float:
        """Time step dt = dt_ratio * t_c."""
        return self.dt_ratio * self.time_unit(normal_stiffness)

    @property
    def mean_diameter(self) -> float:
        """Number-mean diameter (1.154 for the paper's mixture; a continuous distribution:
        its exact mean, that the assemblies' samples scatter about)."""
        if self.polydisperse and self.size_distribution != "discrete":
            return _distribution_mean(self.size_distribution, self.diameters, self.size_spread)
        if self.polydisperse:
            return float(2 * np.mean(self.radii()))
        return (self.n_small * self.d_small + self.n_large * self.d_large) / self.n_disks

    def inertial_number(self, normal_stiffness: float | None = None) -> float:
        """I = (increment / dt) * d_mean * sqrt(rho / p), the definition of DESIGN.md."""
        kn = self.normal_stiffness if normal_stiffness is None else normal_stiffness
        p = self.pressure * kn
        return self.increment / self.dt(kn) * self.mean_diameter * math.sqrt(self.density / p)

    def stability_limit(self, stiffness_ratio: float | None = None,
                        rolling: bool | None = None) -> float:
        """Largest safe dt_ratio: :data:`STABILITY_LIMIT` / sqrt(max(k_n / kn, k_rot / kn)),
        with k_n = kn for the linear law and, for the Hertz law, its tangent stiffness
        d f_n / d delta = 2 E* sqrt(R* delta) at the largest overlap a run can reach (the
        run stops loudly beyond :attr:`overlap_limit` of the smaller radius) on the stiffest
        pair (R* of the two largest disks): :meth:`peak_normal_stiffness`. k_rot = kt (for
        Mindlin's law its k_t at the same overlap, :meth:`mindlin_ratio` of k_n), plus
        with a rolling part (``rolling``; None: ``rolling_friction > 0``) k_r (R* / r)^2 of
        the smallest disk touching the largest (a contact's rolling spring turns the disk
        against a stiffness R*^2 k_r, its tangential spring against r^2 kt)."""
        ratio = self.stiffness_ratio if stiffness_ratio is None else stiffness_ratio
        if self.tangential_law == "mindlin":  # its stiffness at the overlap limit
            ratio = self.peak_normal_stiffness() * self.mindlin_ratio()
        user = USER_LAWS.get(self.tangential_law)
        if user is not None and user.peak_stiffness is not None:
            ratio = float(user.peak_stiffness(self))
        if self.rolling_friction > 0 if rolling is None else rolling:
            r = self.radii() if not (self.polydisperse and self.size_distribution
                                     != "discrete") else 0.5 * np.asarray(self.diameters)
            lever = float(r.max() / (r.min() + r.max()))
            ratio = ratio + self.rolling_stiffness_ratio * lever**2
        return STABILITY_LIMIT / math.sqrt(max(self.peak_normal_stiffness(), ratio))

    def peak_normal_stiffness(self) -> float:
        """The normal law's largest tangent stiffness d f_n / d delta, in kn: 1 for the linear
        law; for the Hertz law 2 E* sqrt(R* delta_max) of the two largest disks (R* = r1 r2 /
        (r1 + r2)) at delta_max = :attr:`overlap_limit` times the smaller of them; for a
        user's normal part its ``peak_stiffness(scene)``."""
        if self.law in USER_LAWS:
            return float(USER_LAWS[self.law].peak_stiffness(self))
        if self.law != "hertz":
            return 1.0
        if self.polydisperse and self.size_distribution != "discrete":
            r1 = r2 = 0.5 * self.diameters[1]
        else:
            r = self.radii()
            r1, r2 = float(r[-1]), float(r[-2]) if r.size > 1 else float(r[-1])
        e_star = self.modulus / (2 * (1 - self.poisson_ratio**2)) / self.d_small
        r_star = r1 * r2 / (r1 + r2)
        return 2 * e_star * math.sqrt(r_star * self.overlap_limit * min(r1, r2))

    def mindlin_ratio(self) -> float:
        """Mindlin's k_t / k_n = 8 G* a / (2 E* a) = 2 (1 - nu) / (2 - nu), the same at every
        overlap (0 without Mindlin's law)."""
        if self.tangential_law != "mindlin":
            return 0.0
        nu = self.poisson_ratio
        return 2 * (1 - nu) / (2 - nu)

    def mindlin_prefactor(self) -> float:
        """Mindlin's 8 G* = 2 E / ((2 - nu) (1 + nu)), in kn per length (0 without Mindlin's
        law): ``ContactLaw.mindlin`` of an assembly of normal stiffness 1."""
        if self.tangential_law != "mindlin":
            return 0.0
        nu = self.poisson_ratio
        return 2 * self.modulus / ((2 - nu) * (1 + nu)) / self.d_small

    def hertz_prefactor(self) -> float:
        """The Hertz law's (4/3) E*, in kn per length (0 for the linear law): ``ContactLaw.
        hertz`` of an assembly of normal stiffness 1."""
        if self.law != "hertz":
            return 0.0
        return 4.0 / 3.0 * self.modulus / (2 * (1 - self.poisson_ratio**2)) / self.d_small

    def to_json(self) -> str:
        """The scene as JSON: the fields of its form (the bidisperse form's JSON holds no
        size distribution field, so that it reads as before they existed)."""
        d = dataclasses.asdict(self)
        if self.shear_drag == 0:  # the default: the JSON reads as before the field existed
            del d["shear_drag"]
        if self.polydisperse:
            for k in _BIDISPERSE_FIELDS:
                del d[k]
        else:
            for k in _DISTRIBUTION_FIELDS:
                if d[k] == getattr(Scene, k):
                    del d[k]
        if self.law == Scene.law:  # the linear law's JSON reads as before the laws existed
            for k in _LAW_FIELDS:
                del d[k]
        for k in _OMITTED_AT_DEFAULT:  # so does one without Mindlin's law or rolling resistance
            if d[k] == getattr(Scene, k):
                del d[k]
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Scene:
        d = json.loads(text)
        d["snapshot_strains"] = tuple(d["snapshot_strains"])
        if d.get("diameters") is not None:  # the bidisperse fields follow from diameters
            for k in _BIDISPERSE_FIELDS:
                d.pop(k, None)
        return cls(**d)


#: Named compaction protocols (the fields they set); "fast" is the Scene's default.
COMPACTION_PROTOCOLS = {
    "fast": {"compaction_dt_ratio": Scene.compaction_dt_ratio,
             "compaction_drag": Scene.compaction_drag,
             "compaction_free_rate": Scene.compaction_free_rate,
             "compaction_preload": Scene.compaction_preload},
    "peer": {"compaction_dt_ratio": None, "compaction_drag": 0.0, "compaction_free_rate": 0.0,
             "compaction_preload": 1.0},
}


#: The size distributions of the size distribution form (``Scene.size_distribution``).
SIZE_DISTRIBUTIONS = ("discrete", "uniform", "lognormal")
_BIDISPERSE_FIELDS = ("n_small", "n_large", "d_small", "d_large")
_LAW_FIELDS = ("law", "modulus", "poisson_ratio")
#: fields left out of the JSON at their defaults (a scene without them reads as before they
#: existed)
_OMITTED_AT_DEFAULT = ("tangential_law", "contact_point_torque", "rolling_friction",
                   "rolling_stiffness_ratio", "rolling_damping")
_DISTRIBUTION_FIELDS = ("diameters", "fractions", "disks", "size_distribution", "size_spread",
                        "size_seed")


def _floats(values, name: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in np.atleast_1d(np.asarray(values, dtype=float)))
    except (TypeError, ValueError):
        raise ValueError(f"Scene: {name} = {values!r} is out of range (allowed: a sequence "
                         "of numbers)") from None


def _class_counts(fractions, disks: int) -> list[int]:
    """Disks per size class: floor(f * disks), the rest to the largest remainders (the first
    class first among equal remainders)."""
    exact = np.asarray(fractions, np.float64) * disks
    counts = np.floor(exact + 1e-9).astype(int)
    rest = disks - int(counts.sum())
    if rest > 0:
        counts[np.argsort(-(exact - counts), kind="stable")[:rest]] += 1
    return counts.tolist()


def _sample_diameters(kind: str, bounds, spread: float, n: int, seed) -> np.ndarray:
    """(n,) diameters of a continuous distribution within ``bounds`` (unsorted); ``seed``:
    numpy's generator seed (an integer or a tuple of integers)."""
    rng = np.random.default_rng(seed)
    lo, hi = bounds
    if kind == "uniform":
        return rng.uniform(lo, hi, n)
    median, out = math.sqrt(lo * hi), np.empty(0)
    while out.size < n:  # the truncated lognormal by rejection
        d = median * np.exp(spread * rng.standard_normal(2 * n))
        out = np.concatenate([out, d[(d >= lo) & (d <= hi)]])
    return out[:n]


def _distribution_mean(kind: str, bounds, spread: float) -> float:
    """The exact mean diameter of a continuous distribution (the lognormal's truncated to
    ``bounds``: median m, d = m exp(spread z), z standard normal in [a, b])."""
    lo, hi = bounds
    if kind == "uniform":
        return 0.5 * (lo + hi)
    median = math.sqrt(lo * hi)
    a, b = math.log(lo / median) / spread, math.log(hi / median) / spread

    def phi(x):
        return 0.5 * (1 + math.erf(x / math.sqrt(2)))

    return (median * math.exp(0.5 * spread**2) * (phi(b - spread) - phi(a - spread))
            / (phi(b) - phi(a)))


def _check(ok: bool, name: str, value, allowed: str) -> None:
    if not ok:
        raise ValueError(f"Scene: {name} = {value!r} is out of range (allowed: {allowed})")
