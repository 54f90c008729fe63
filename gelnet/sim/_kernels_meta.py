"""Index constants shared by the numba kernels and their numpy references (no numba import)."""

NTAB = 10
T_RCUT, T_MORSE, T_MCUT, T_FC, T_LUB, T_LUBCUT, T_A, T_RCC, T_GAMMA, T_RCD = range(NTAB)
#: P_LE: 1 under Lees-Edwards (images stream at +-rate Ly, velocities remapped at the y faces, implicit drag towards
#: the affine profile); 0 for the authors' HOOMD ``BoxShear`` (the box tilts, nothing else knows of the flow)
P_KAPPA, P_CRANGE, P_HMIN, P_KT, P_DT, P_LE = range(6)
NPRM = 6
