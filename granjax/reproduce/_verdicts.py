"""One rule for every verdict of the reports: a value, its standard error and a reference in,
a record out.

:func:`verdict` is the only place where "above", "below", "consistent with", "reproduced",
"holds" or "excluded" is decided: a difference is called above or below only when it is at
least :data:`RESOLVED` combined standard errors (|z| >= 2); otherwise the value is
"consistent with" the reference, and without a standard error no side is claimed at all.
Identities (a relation that holds on every graph by construction, such as Euler's relation
behind Eq. avgMi) are labelled as identities, whatever their z. The record is what
``summary.json`` keeps under ``verdicts`` and what the report's sentence is phrased from
(:func:`phrase`).
"""

from __future__ import annotations

import math

#: |z| at and above which a difference is called resolved (above / below).
RESOLVED = 2.0

#: The kinds of :func:`verdict`.
KINDS = ("comparison", "upper_bound", "range", "identity")


def _ok(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def verdict(statistic: str, value, se, reference, reference_se=None, *,
            kind: str = "comparison") -> dict:
    """The verdict record of ``value`` ± ``se`` against ``reference`` ± ``reference_se``.

    Args:
      statistic: the name the record is kept under (a summary key, or a dotted path).
      value: the measured value (None or NaN: no verdict, ``words`` "no value").
      se: its standard error (None or NaN: no side claimed, ``words`` "no standard error").
      reference: the reference value; for ``kind="range"`` a (lo, hi) pair.
      reference_se: the reference's standard error (None: exact, e.g. the paper's
        number, which states none).
      kind: ``"comparison"`` (words "above" / "below" / "consistent with"),
        ``"upper_bound"`` (the reference is a bound the value should stay under: "above the
        bound" / "below the bound" / "consistent with the bound"), ``"range"`` (z from the
        nearer edge, 0 inside: "above" / "below" / "within") or ``"identity"`` (words
        "identity": it holds by construction and tests bookkeeping only).

    Returns:
      ``{"statistic", "value", "se", "reference", "reference_se", "z", "words", "kind"}``;
      z = (value − reference) / sqrt(se² + reference_se²) (None without an s.e.).

    Raises:
      ValueError: an unknown ``kind``.
    """
    if kind not in KINDS:
        raise ValueError(f"verdict: kind = {kind!r}, expected one of {KINDS}")
    rec = {"statistic": statistic, "value": value if _ok(value) else None,
           "se": se if _ok(se) else None,
           "reference": list(reference) if kind == "range" else reference,
           "reference_se": reference_se if _ok(reference_se) else None, "z": None,
           "words": "no value", "kind": kind}
    if not _ok(value) or reference is None:
        return rec
    if kind == "range":
        lo, hi = reference
        d = value - hi if value > hi else value - lo if value < lo else 0.0
    else:
        d = value - reference
    comb = math.hypot(se if _ok(se) else 0.0, reference_se if _ok(reference_se) else 0.0)
    z = d / comb if comb > 0 else None
    rec["z"] = z
    if kind == "identity":
        rec["words"] = "identity"
    elif kind == "range" and d == 0.0:
        rec["words"] = "within"
    elif z is None:
        rec["words"] = "no standard error"
    elif abs(z) < RESOLVED:
        rec["words"] = "consistent with the bound" if kind == "upper_bound" else "consistent with"
    else:
        side = "above" if z > 0 else "below"
        rec["words"] = f"{side} the bound" if kind == "upper_bound" else side
    return rec


def resolved(rec: dict) -> bool:
    """Whether a record's difference is resolved (|z| >= :data:`RESOLVED`)."""
    return rec.get("z") is not None and abs(rec["z"]) >= RESOLVED and rec["kind"] != "identity"


def ztext(rec: dict) -> str:
    """"z = +4.1" of a record ("no s.e." without one)."""
    return "no s.e." if rec.get("z") is None else f"z = {rec['z']:+.1f}"


def phrase(rec: dict, digits: int = 3, pct: bool = False, what: str = "the paper's") -> str:
    """The sentence fragment of a comparison record: "0.016 below the paper's 3.23 (z = −4.1)"
    or "consistent with the paper's 3.23 (z = +1.2)"; the z is always quoted."""
    ref = rec["reference"]
    if rec["value"] is None or ref is None:
        return f"{what} {ref}: no value here"
    k = 100.0 if pct else 1.0
    unit = " points" if pct else ""
    if rec["kind"] == "range":
        r = "–".join(f"{k * x:.{max(digits + 1, 4)}g}" for x in ref) + (" %" if pct else "")
    else:
        r = f"{k * ref:.{max(digits + 1, 4)}g}{' %' if pct else ''}"
    w = rec["words"]
    if w == "identity":
        return f"equal to {r} by an identity ({ztext(rec)}; bookkeeping, not a test)"
    if rec["kind"] == "upper_bound":
        what, w = f"{what} bound", w.replace(" the bound", "")
    if w in ("consistent with", "within"):
        return f"{w} {what} {r} ({ztext(rec)})"
    d = rec["value"] - (ref if rec["kind"] != "range" else
                        (ref[1] if rec["value"] > ref[1] else ref[0]))
    if w == "no standard error":
        return (f"{k * d:+.{digits}f}{unit} from {what} {r} (no s.e.: neither above nor "
                "below is claimed)")
    return f"{k * abs(d):.{digits}f}{unit} {w} {what} {r} ({ztext(rec)})"


def std_se(std: float, samples: int) -> float | None:
    """Standard error of a standard deviation from ``samples`` independent draws of a normal
    variable, std / sqrt(2 (n − 1)); None for n < 2."""
    if not _ok(std) or samples < 2:
        return None
    return std / math.sqrt(2.0 * (samples - 1))


def find(s: dict, statistic: str) -> dict | None:
    """The record named ``statistic`` among ``s["verdicts"]`` (None if absent)."""
    return next((v for v in s.get("verdicts") or [] if v["statistic"] == statistic), None)


# -- every verdict of a report -------------------------------------------------------------------

def pooled_sweep_se(dem_sem, assemblies: int) -> tuple[float | None, int]:
    """(s.e., dof) of one μ level of the friction sweep from the within-level standard
    deviation pooled over every level: with B assemblies per level each level's own s.e. has
    B − 1 degrees of freedom (one for B = 2), too few to weigh a verdict by; pooled over K
    levels it has K (B − 1). None without finite s.e."""
    v = [x for x in dem_sem if _ok(x)]
    if not v or assemblies < 2:
        return None, 0
    var = sum(assemblies * x**2 for x in v) / len(v)  # mean within-level variance
    return math.sqrt(var / assemblies), len(v) * (assemblies - 1)


def sweep_verdicts(f9) -> list[dict]:
    """Model II − DEM at each μ of the sweep against 0 (``friction_sweep.mu=<μ>``), each
    with the pooled s.e. of :func:`pooled_sweep_se`."""
    if not f9:
        return []
    se, _dof = pooled_sweep_se(f9.dem_sem, f9.assemblies_per_friction)
    return [verdict(f"friction_sweep.mu={m:g}", p - d, se, 0.0)
            for m, d, p in zip(f9.friction, f9.dem, f9.model2, strict=True)]


def summary_verdicts(s: dict, r, low: dict | None) -> list[dict]:
    """Every verdict the report states, each from :func:`verdict` (the records of
    ``summary.json``'s ``verdicts``; the report's sentences are phrased from them).

    Args:
      s: the summary without its ``verdicts`` (its ``limit`` entries included).
      r: the :class:`~granjax.reproduce._records.Reproduction`.
      low: the lowest-I run's numbers (:func:`granjax.reproduce._report.lowest`).
    """
    from granjax import paper

    out = []
    refs = {"mean_coordination": paper.MEAN_COORDINATION,
            "rattler_fraction": paper.RATTLER_FRACTION,
            "journal_entropy": paper.JOURNAL_ENTROPY}
    hsys = s.get("journal_entropy_systematic")
    hsys = hsys["total"] if hsys and _ok(hsys.get("total")) else None

    def full(name, se):  # H_l: its systematic (terminus rule, forced entries) in quadrature
        if name != "journal_entropy" or hsys is None or not _ok(se):
            return se
        return math.hypot(se, hsys)

    for name, ref in refs.items():
        out.append(verdict(name, s.get(name), full(name, s.get(name + "_sem")), ref))
        if low and _ok(low.get(name)):
            out.append(verdict(f"lowest_inertial.{name}", low[name],
                               full(name, low.get(name + "_sem")), ref))
        lim = (s.get("limit") or {}).get(name)
        if lim:
            out.append(verdict(f"limit.{name}", lim["x0"], full(name, lim["total_se"]), ref))
    nb = s.get("mean_coordination")
    if _ok(nb) and nb > 2:
        out.append(verdict("mean_valence", s.get("mean_valence"), s.get("mean_valence_sem"),
                           paper.mean_valence_of(nb), kind="identity"))
        out.append(verdict("journal_mean_l", s.get("journal_mean_l"),
                           s.get("journal_mean_l_sem"), paper.mean_valence_of(nb),
                           kind="identity"))
        out.append(verdict("journal_mean_dm", s.get("journal_mean_dm"),
                           s.get("journal_mean_dm_sem"), paper.mean_delta_m_of(nb),
                           kind="identity"))
    h = s.get("journal_entropy")
    if _ok(h) and _ok(s.get("model1_entropy")):
        se = math.hypot(s.get("journal_entropy_sem") or 0.0, hsys or 0.0) or None
        out.append(verdict("entropy_gap", s["model1_entropy"] - h, se, 0.0))
    d, ds = s.get("distances") or {}, s.get("distances_sem") or {}
    for k in ("model1", "model2", "model3"):
        out.append(verdict(f"distances.{k}", d.get(k), ds.get(k), paper.DISTANCES[k]))
    for a, b, label in (("model1", "model2", "I_minus_II"), ("model2", "model3", "II_minus_III")):
        if _ok(d.get(a)) and _ok(d.get(b)):
            se = math.hypot(ds.get(a) or 0.0, ds.get(b) or 0.0) or None
            out.append(verdict(f"table2_order.{label}", d[a] - d[b], se, 0.0))
    for key, ref in (("deficit_small_deg", paper.DEFICIT_SMALL_DEG),
                     ("deficit_large_deg", paper.DEFICIT_LARGE_DEG)):
        out.append(verdict(key, s.get(key), s.get(key + "_sem"), ref))
    out.append(verdict("peak_strain", s.get("peak_strain"), s.get("peak_strain_sem"),
                       paper.PEAK_STRAIN))
    out.append(verdict("critical_strain", s.get("critical_strain"),
                       s.get("critical_strain_sem"), paper.CRITICAL_STRAIN, kind="range"))
    seeds = r.journals.seed_study.get("seeds") or 0
    for key, bound in (("journal_entropy_seed_spread", paper.SEED_SPREAD_ENTROPY),
                       ("journal_seed_spread_p5", paper.SEED_SPREAD_P5)):
        x = s.get(key)
        out.append(verdict(key, x, std_se(x, seeds), bound, kind="upper_bound"))
    out += sweep_verdicts(r.sweep)
    c = s.get("q_over_p_lammps")
    if c:
        out.append(verdict("q_over_p_lammps", c["granjax"], c["granjax_sem"], c["lammps"],
                           c["lammps_sem"]))
    p = s.get("seed_delta_m_persistence")
    if p:
        out.append(verdict("seed_delta_m_persistence", p["kept"], p["kept_sem"],
                           p["random_redraw"]))
        x = p.get("restricted_default_face")
        out.append(verdict("seed_spread_p5_default_face_seeds", x,
                           std_se(x, p.get("restricted_default_face_seeds") or 0),
                           paper.SEED_SPREAD_P5, kind="upper_bound"))
    x, xs = s.get("compaction_indentation"), s.get("compaction_indentation_sem")
    if _ok(x):
        out.append(verdict("compaction_indentation.whole_overlap", x, xs,
                           paper.COMPACTION_INDENTATION))
        out.append(verdict("compaction_indentation.per_disk", 0.5 * x,
                           0.5 * xs if _ok(xs) else None, paper.COMPACTION_INDENTATION))
    return out
