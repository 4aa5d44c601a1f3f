"""Vessel hydrodynamics: KCS-like hull geometry and BEM (Capytaine) RAO generation.

``kcs_hull`` is pure numpy (hull form, panel mesh, hydrostatic checks);
``compute_kcs_rao`` runs Capytaine (imported lazily) and writes
``ahc_env/vessel/data/kcs_rao.csv``.
"""
