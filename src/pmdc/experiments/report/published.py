"""The paper's published figures (Tables I and II, its model-evaluation counts), as printed.

The paper's A-SAC augments the state with the actions alone (its Section on the augmented MDP),
so its figures sit beside ``asac-no-age``, the same form here.
"""

from __future__ import annotations

#: The paper's Table I (s per 80k steps on an RTX 3080, mean of 3 runs), as published.
PAPER_TABLE_I = {
    "pmdc-absp": {"paper-90-130": 2122, "paper-170-210": 2808, "paper-250-290": 3504},
    "pmdc": {"paper-90-130": 1538, "paper-170-210": 1560, "paper-250-290": 1577},
    "asac-no-age": {"paper-90-130": 1451, "paper-170-210": 1461, "paper-250-290": 1477},
    "sac": {"paper-90-130": 1477, "paper-170-210": 1450, "paper-250-290": 1457},
}


#: The paper's Table II (reward over the final training episode, mean ± std), as published.
PAPER_TABLE_II = {
    "pmdc": {
        "paper-90-130": "-0.030 ± 0.013",
        "paper-170-210": "-0.038 ± 0.020",
        "paper-250-290": "-0.043 ± 0.031",
    },
    "asac-no-age": {
        "paper-90-130": "-0.034 ± 0.018",
        "paper-170-210": "-0.034 ± 0.012",
        "paper-250-290": "-0.15 ± 0.17",
    },
    "sac": {
        "paper-90-130": "-0.053 ± 0.14",
        "paper-170-210": "-0.24 ± 0.33",
        "paper-250-290": "-0.25 ± 0.31",
    },
}


#: Model evaluations per episode the paper states (alpha + T and alpha x T, T = 50).
PAPER_EVALUATIONS = {
    "pmdc": {"paper-90-130": 58, "paper-170-210": 66, "paper-250-290": 74},
    "pmdc-absp": {"paper-90-130": 400, "paper-170-210": 800, "paper-250-290": 1200},
}
