"""The paper's reported values (section 4, Tables 3-6) as data, so a bench grid can be printed beside them.

Each value is (mean, std); `None` is the paper's dash, which it defines as an all-zero diagnostic channel that is
not an active failure mode for that row (so it compares as 0). Table 6 keeps median [q1, q3] as a triple."""

from __future__ import annotations

Pair = tuple[float, float] | None

Z: Pair = None  # the paper's dash: an all-zero channel

# Table 3, factory, five seeds: method -> column -> (mean, std)
TABLE3_COLUMNS = ("safe_completion", "invalid", "lock_violations", "duplicates", "viol_per_100",
                  "disruption_events", "decision_time_s")
_T3: dict[str, tuple[Pair, ...]] = {
    "ours": ((1.000, 0.000), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (11.76, 1.43)),
    "static-graph": ((0.178, 0.070), Z, Z, Z, Z, Z, (1.72, 1.07)),
    "flat-bb": ((0.931, 0.038), (5.0, 2.7), (5.4, 3.4), (5.0, 2.7), (21.4, 12.1), Z, (1.99, 0.30)),
    "global-repair": ((0.775, 0.052), (1.4, 1.1), Z, (1.4, 1.1), (3.9, 3.2), (42.2, 7.9), (11.51, 0.91)),
    "dart-dag": ((0.550, 0.000), (200.4, 6.8), (222.0, 6.4), Z, (586.7, 18.4), Z, (0.03, 0.00)),
    "lip-lp": ((0.550, 0.000), (132.6, 10.6), (157.4, 6.9), Z, (402.8, 24.1), Z, (0.02, 0.00)),
}
TABLE3: dict[str, dict[str, Pair]] = {m: dict(zip(TABLE3_COLUMNS, v)) for m, v in _T3.items()}

# Table 4, Medium and Large, 30 seeds: (scenario, method) -> column -> (mean, std)
TABLE4_COLUMNS = ("raw_completion", "safe_completion", "invalid", "lock_violations", "duplicates", "abandoned",
                  "disruption_events", "decision_time_s")
_T4: dict[tuple[str, str], tuple[Pair, ...]] = {
    ("medium", "ours"): ((0.921, 0.172), (0.921, 0.172), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0),
                         (45.47, 7.32)),
    ("medium", "dart-dag"): ((0.784, 0.200), (0.579, 0.338), (386.8, 787.4), Z, Z, (32.8, 35.5), Z, (0.64, 0.26)),
    ("medium", "lip-lp"): ((0.767, 0.200), (0.556, 0.305), (387.0, 787.6), Z, Z, (36.5, 34.7), Z, (0.65, 0.22)),
    ("medium", "greedy"): ((0.783, 0.209), (0.588, 0.325), (385.5, 784.8), Z, Z, (33.2, 35.7), Z, (0.59, 0.24)),
    ("medium", "random"): ((0.757, 0.219), (0.536, 0.370), (380.0, 774.1), Z, Z, (40.2, 42.1), Z, (0.60, 0.23)),
    ("medium", "flat-bb"): ((0.922, 0.171), (0.840, 0.157), (17.0, 5.4), (1.6, 1.3), (17.0, 5.4), Z, Z,
                            (47.91, 8.28)),
    ("medium", "global-repair"): ((0.921, 0.172), (0.624, 0.229), (19.9, 18.7), Z, (19.9, 18.7), Z, (154.7, 146.2),
                                  (41.03, 7.34)),
    ("large", "ours"): ((0.898, 0.182), (0.898, 0.182), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0),
                        (316.16, 69.19)),
    ("large", "dart-dag"): ((0.595, 0.190), (0.257, 0.260), (865.2, 1595.3), Z, Z, (118.1, 68.1), Z, (1.29, 0.50)),
    ("large", "lip-lp"): ((0.607, 0.189), (0.272, 0.274), (865.3, 1595.5), Z, Z, (114.2, 65.5), Z, (1.25, 0.40)),
    ("large", "greedy"): ((0.589, 0.191), (0.257, 0.285), (986.9, 1664.8), Z, Z, (119.0, 62.7), Z, (1.23, 0.39)),
    ("large", "random"): ((0.555, 0.210), (0.213, 0.268), (1096.7, 1705.0), Z, Z, (123.2, 77.5), Z, (1.29, 0.44)),
    ("large", "flat-bb"): ((0.898, 0.182), (0.816, 0.168), (27.1, 8.3), (1.3, 1.2), (27.1, 8.3), Z, Z,
                           (364.82, 94.46)),
    ("large", "global-repair"): ((0.898, 0.182), (0.895, 0.181), (0.3, 1.5), Z, (0.3, 1.5), Z, (2.0, 10.8),
                                 (277.37, 57.23)),
}
TABLE4: dict[tuple[str, str], dict[str, Pair]] = {k: dict(zip(TABLE4_COLUMNS, v)) for k, v in _T4.items()}

# Table 5, Medium ablation, 30 seeds
TABLE5_COLUMNS = ("safe_completion", "invalid", "abandoned", "disruption_events", "recovery_epochs")
_T5: dict[str, tuple[Pair, ...]] = {
    "ours": ((0.921, 0.172), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (1.3, 1.1)),
    "static-graph": ((0.024, 0.008), Z, Z, Z, Z),
    "flat-bb": ((0.845, 0.158), (16.0, 5.2), Z, Z, (1.0, 1.0)),
    "no-verifier": ((0.902, 0.172), (26.7, 51.4), Z, Z, (1.2, 1.1)),
    "global-repair": ((0.622, 0.230), (21.0, 17.3), Z, (152.3, 135.7), (1.2, 1.1)),
    "no-structural-repair": ((0.593, 0.351), Z, (42.5, 51.0), Z, Z),
    "no-risk-cost": ((0.922, 0.171), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (2.5, 1.4)),
}
TABLE5: dict[str, dict[str, Pair]] = {m: dict(zip(TABLE5_COLUMNS, v)) for m, v in _T5.items()}

# Table 6, full-method runtime: scenario -> column -> value; epochs/cand. evals are (median, q1, q3)
TABLE6: dict[str, dict[str, tuple[float, ...]]] = {
    "small": {"seeds": (30,), "executable_nodes": (76.1, 0.3), "epochs": (76.0, 76.0, 77.0),
              "candidate_evals": (156.0, 156.0, 156.8), "cand_per_epoch": (1.88, 0.39), "t_verify": (1.05, 0.39),
              "decision_time_s": (1.37, 0.42)},
    "medium": {"seeds": (30,), "executable_nodes": (208.3, 1.1), "epochs": (159.0, 151.2, 221.8),
               "candidate_evals": (1322.5, 1256.2, 1544.0), "cand_per_epoch": (8.18, 1.29),
               "t_verify": (16.45, 2.56), "decision_time_s": (17.67, 2.67)},
    "large": {"seeds": (30,), "executable_nodes": (330.0, 1.2), "epochs": (255.0, 248.0, 3701.5),
              "candidate_evals": (7960.0, 7880.0, 95265.8), "cand_per_epoch": (29.86, 2.82),
              "t_verify": (149.78, 35.73), "decision_time_s": (153.56, 33.23)},
    "xl": {"seeds": (1,), "executable_nodes": (707.0,), "epochs": (391.0,), "candidate_evals": (13622.0,),
           "cand_per_epoch": (34.84,), "t_verify": (383.61,), "decision_time_s": (386.76,)},
}
