"""Mechanics of bond networks: pair potentials, Born and non-affine shear moduli, FIRE minimisation.

- :class:`Morse`, :class:`HarmonicSpring`, :class:`HarmonicRepulsion`: pair potentials on the
  surface gap with analytic derivatives (interface :class:`PairPotential`).
- :func:`shear_modulus`: G = G_A - G_NA with the per-bond and per-class split.
- :func:`born_modulus`, :func:`affine_force_field`, :func:`hessian`: the pieces.
- :func:`minimize`: FIRE energy minimisation with free bonds, Newton polish and a Hessian check.
- :class:`FireMinimizer`: the FIRE stage as an object (state, ``step()`` / ``run(n)``, ``converged``).
"""

from ._elastic import affine_force_field, born_modulus, hessian
from ._fire import FireMinimizer
from ._minimize import MinimizeResult, minimize
from ._modulus import ModulusDiagnostics, ShearModulus, shear_modulus
from ._potentials import HarmonicRepulsion, HarmonicSpring, Morse, PairPotential, SumPotential

__all__ = [
    "PairPotential",
    "Morse",
    "HarmonicSpring",
    "HarmonicRepulsion",
    "SumPotential",
    "born_modulus",
    "affine_force_field",
    "hessian",
    "shear_modulus",
    "ShearModulus",
    "ModulusDiagnostics",
    "minimize",
    "FireMinimizer",
    "MinimizeResult",
]
