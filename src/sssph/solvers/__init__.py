"""Time stepping of M dT/dt = G T + s, Krylov solvers and preconditioners."""
