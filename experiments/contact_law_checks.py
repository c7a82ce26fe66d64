"""The contact laws' analytic checks, measured (the numbers behind tests/test_dem_laws.py and
tests/test_dem_rolling.py): a head-on two-disk collision's coefficient of restitution under
``damping_for_restitution(e)`` for both normal laws, the undamped Hertz contact's duration and
largest overlap against Hertz's formulas at two impact speeds (T ~ v^(-1/5)), and a disk under
a constant torque below and above the rolling cap.

Writes ``OUT/contact_laws/checks.json``.

Run:  python experiments/contact_law_checks.py [--out results]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=ROOT / "results")
    args = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import test_dem_laws as laws  # the tests' two-disk collisions, the same code
    import test_dem_rolling as rolling

    from granjax import io
    from granjax.dem import Scene, contact

    doc = {"restitution": [], "hertz_duration": [], "rolling_torque": []}
    for law in ("linear", "hertz"):
        kw = {"modulus": laws.MODULUS} if law == "hertz" else {}
        scene = Scene(n_small=2, n_large=0, law=law, dt_ratio=0.01, **kw)
        for e in (0.5, 0.9):
            zeta = float(contact.damping_for_restitution(e, law))
            got, steps, _ = laws._collide(scene, 0.02, damping=zeta)
            doc["restitution"].append({"law": law, "requested": e, "damping_ratio": zeta,
                                       "measured": got, "error": got - e,
                                       "contact_steps": steps, "dt_ratio": 0.01})
    scene = Scene(n_small=2, n_large=0, law="hertz", modulus=laws.MODULUS, damping_ratio=0.0,
                  dt_ratio=0.005)
    m_eff = 0.5 * math.pi * 0.25
    k = scene.hertz_prefactor() * math.sqrt(0.25)
    for v in (0.002, 0.064):
        e, n, worst = laws._collide(scene, v)
        t = 3.2145 * (m_eff**2 / (k**2 * v)) ** 0.2
        peak = (1.25 * m_eff * v**2 / k) ** 0.4
        doc["hertz_duration"].append({
            "speed": v, "duration": n * scene.dt(), "formula": t,
            "relative_error": n * scene.dt() / t - 1, "steps": n,
            "largest_overlap": 0.5 * worst, "overlap_formula": peak,
            "overlap_relative_error": 0.5 * worst / peak - 1, "restitution": e})
    d = doc["hertz_duration"]
    doc["hertz_duration_ratio"] = d[1]["duration"] / d[0]["duration"]
    doc["hertz_duration_ratio_formula"] = (d[1]["speed"] / d[0]["speed"]) ** -0.2
    for fraction in (0.8, 1.2):
        spins, angles, moments, cap, inertia, k_rot = rolling._spin_under_torque(fraction)
        half = len(spins) // 2
        doc["rolling_torque"].append({
            "torque_over_cap": fraction, "final_spin": float(spins[-1]),
            "final_angle": float(angles[-1]), "static_angle": fraction * cap / k_rot,
            "largest_moment_over_cap": float(abs(moments).max() / cap),
            "spin_rate_last_half": float((spins[-1] - spins[half])
                                         / ((len(spins) - 1 - half) * 0.05)),
            "spin_rate_formula": (fraction - 1) * cap / inertia if fraction > 1 else 0.0})
    out = args.out / "contact_laws" / "checks.json"
    io.atomic_write_json(out, doc, indent=1)
    for r in doc["restitution"]:
        print(f"{r['law']:6s} e = {r['requested']}: measured {r['measured']:.5f} "
              f"({r['error']:+.1e}), zeta_n {r['damping_ratio']:.5f}")
    for r in doc["hertz_duration"]:
        print(f"Hertz v = {r['speed']}: duration {r['duration']:.4f} (formula {r['formula']:.4f}, "
              f"{r['relative_error']:+.2%}), overlap {r['overlap_relative_error']:+.1e}")
    print(f"duration ratio {doc['hertz_duration_ratio']:.4f} (formula "
          f"{doc['hertz_duration_ratio_formula']:.4f})")
    for r in doc["rolling_torque"]:
        print(f"torque {r['torque_over_cap']} x cap: final spin {r['final_spin']:.2e}, angle "
              f"{r['final_angle']:.4e} (static {r['static_angle']:.4e}), rate "
              f"{r['spin_rate_last_half']:.4e} (formula {r['spin_rate_formula']:.4e})")
    print(f"wrote {out}")
    return doc


if __name__ == "__main__":
    main()
