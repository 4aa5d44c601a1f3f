"""The study's published results (Tables 4-6) and how to line ours up with them."""

from __future__ import annotations

#: Tables 4-6: heave compensation %, and the rms of the compensated motion, m.
PAPER_COMPENSATION_PCT = {
    "slight": {"PD": 86.64, "MPC": 90.07, "LQI": 82.82, "SMC": 96.56},
    "moderate": {"PD": 89.77, "MPC": 92.38, "LQI": 87.09, "SMC": 90.63},
    "rough": {"PD": 92.10, "MPC": 94.09, "LQI": 89.98, "SMC": 92.53},
}
PAPER_RMS_COMPENSATED_M = {
    "slight": {"PD": 0.0035, "MPC": 0.0026, "LQI": 0.0045, "SMC": 0.0009},
    "moderate": {"PD": 0.0298, "MPC": 0.0222, "LQI": 0.0376, "SMC": 0.0273},
    "rough": {"PD": 0.0767, "MPC": 0.0574, "LQI": 0.0973, "SMC": 0.0725},
}
#: Uncompensated rms the paper quotes from its own realisations (section 5), m.
PAPER_RMS_UNCOMPENSATED_M = {"slight": 0.0262, "moderate": 0.2913, "rough": 0.9712}

#: Registry name -> the label used in the tables (the paper's four, then variants).
TABLE_LABELS = {
    "pd": "PD", "lqi": "LQI", "mpc": "MPC", "smc": "SMC",
    "mpc-causal": "MPC-causal", "mpc-tuned": "MPC-tuned", "smc-eq37": "SMC-eq37", "smc-fd": "SMC-fd",
    "oracle": "Oracle",
}
