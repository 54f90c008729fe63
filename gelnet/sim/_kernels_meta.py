"""Index constants shared by the numba kernels and their numpy references (no numba import)."""

NTAB = 10
T_RCUT, T_MORSE, T_MCUT, T_FC, T_LUB, T_LUBCUT, T_A, T_RCC, T_GAMMA, T_RCD = range(NTAB)
P_KAPPA, P_CRANGE, P_HMIN, P_KT, P_DT = range(5)
NPRM = 5
