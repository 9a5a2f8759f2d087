"""Controllers, thrust allocation and reference generators. Pure numpy: no I/O, no asyncio.

Conventions: η = [x, y, z, ψ] (NED, m and rad), ν = [u, v, w, r] (body, m/s and rad/s),
F = [F_u, F_v, F_w, T_r] (body, N and N·m). Arrays carry the 4 DOF on axis 0 and may have
trailing batch axes (shape (4, N)) so the Monte Carlo runs N vehicles at once.
"""
