"""The reference wing: what the best possible answer is.

The exact optimum k* of every step (:mod:`.kstar`: the closed form, the LP, the cross-checks)
and the TOPP-RA minimum time of a run's own joint path (:mod:`.toppra`).

Imports: ``problem`` (and ``errors``, ``columns``).
"""
