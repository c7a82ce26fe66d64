"""The numbers of the reproduced paper, in one place.

Kuhn, *Dense granular flow at the critical state: maximum entropy and topological disorder*
(Donald P. Shiley School of Engineering, University of Portland; arXiv:1812.10322). Every
writer that quotes the paper (the reproduction's report and figures, the studies,
``experiments/``) reads the value here; the comment beside each names the section or
equation it is read from.

The scene itself (468 disks of d = 1 and 208 of d = 1.5, μ = 0.5, kt = kn, p = 2e-4 kn,
increment 1e-6) is :class:`granjax.dem.Scene`'s defaults; the constants below that repeat it
(:data:`DISKS_SMALL`, …) are for prose only.
"""

from __future__ import annotations

#: Sec. "Simulation methods and results — Method I": 676 bi-disperse disks.
DISKS_SMALL = 468
DISKS_LARGE = 208
DIAMETER_RATIO = 1.5
#: Friction coefficient of the main runs.
FRICTION = 0.5
#: Mean stress in units of kn.
MEAN_STRESS = 2e-4
#: Strain increment per step.
INCREMENT = 1e-6
#: Number of assemblies.
ASSEMBLIES = 168
#: Graphs: five strains between 16 % and 25 % × 168 assemblies.
GRAPHS = 840
#: Compaction target: "average contact indentation 0.0002 times the average radius".
COMPACTION_INDENTATION = 2e-4

#: "a peak stress at strain −ε11 = 2 %".
PEAK_STRAIN = 0.02
#: "The critical state condition was attained at compressive strains of 16–18 %".
CRITICAL_STRAIN = (0.16, 0.18)
#: The snapshot window: "five strains between −ε11 = 16 % and 25 %".
WINDOW = (0.16, 0.25)

#: "the average valence l̄ = 5.24".
MEAN_VALENCE = 5.24
#: "the average coordination number n̄ = 3.23 among load-bearing particles".
MEAN_COORDINATION = 3.23
#: "About 11 % of particles were non-load-bearing rattlers".
RATTLER_FRACTION = 0.11
#: "a measured entropy H_l of 3.191".
JOURNAL_ENTROPY = 3.191
#: "compared with a prediction of 3.306 (Eq. Hl)" — Model I at the paper's n̄.
MODEL1_ENTROPY = 3.306
#: Seed study, one graph, fifty seeds: "less than 9 % of the mean probabilities" (P_{5,ΔM}).
SEED_SPREAD_P5 = 0.09
#: "... and the resulting entropy H_l is affected by less than 0.5 %".
SEED_SPREAD_ENTROPY = 0.005
#: Fifty seeds in the seed study.
SEEDS = 50
#: "An upper bound of 14 was applied to l".
L_MAX = 14

#: Model II's n̄ at μ = 0.5: "the estimated average is 3.40".
MODEL2_MEAN_COORDINATION = 3.40
#: Fig. 9: "n̄ is over-predicted for all but the lowest friction coefficients, μ ≈ 0.10".
MODEL2_CROSSING_FRICTION = 0.10
#: "average deficits of 162° and 172° for the small and large particles".
DEFICIT_SMALL_DEG = 162.0
DEFICIT_LARGE_DEG = 172.0
#: Model III's reading of Eq. (PlDeltaMIII) as the equation is written
#: (:func:`granjax.entropy.minxent_particles`, ``reading="cell"``).
MODEL3_READING = "cell"
#: Table 2: distances Σ P ln(P / P_DEM) of Models I, II, III from the DEM's P_n.
DISTANCES = {"model1": 0.268, "model2": 0.077, "model3": 0.019}


def entropy_gap() -> float:
    """The paper's Model I prediction minus its measured H_l (both at n̄ = 3.23)."""
    return MODEL1_ENTROPY - JOURNAL_ENTROPY


def mean_valence_of(mean_coordination: float) -> float:
    """l̄ = 2 n̄ / (n̄ − 2) (paper Eq. avgli), exact on every cellular graph on the torus."""
    return 2.0 * mean_coordination / (mean_coordination - 2.0)


def mean_delta_m_of(mean_coordination: float) -> float:
    """⟨ΔM⟩ = n̄ / (n̄ − 2) (paper Eq. avgMi)."""
    return mean_coordination / (mean_coordination - 2.0)
