"""The problem wing: what is posed at every control step.

Formulation (5) and its QP data (:mod:`.formulation`), the robots (:mod:`.robots`: pinocchio
models from URDF or DH tables), the desired paths (:mod:`.paths`) and the noise (:mod:`.noise`:
the harmonic model and its three channels).

Imports: ``errors`` and ``columns`` only.
"""
