"""The world's integrators, each a module: the exact step of a linear two-state system
(:mod:`.exact`), classical RK4 (:mod:`.rk4`) and Dormand-Prince 5(4) with error control
(:mod:`.dopri5`). Each is tested by its order of convergence (``tests/test_integrators.py``).
"""
