"""mjxevo: modular neuroevolution of legged-robot controllers on MuJoCo MJX.

Reproduces Valsalam & Miikkulainen, "Modular Neuroevolution for Multilegged Locomotion"
(GECCO 2008). The data flow: config → robots → symmetry (coupled cell system) → networks →
controllers → sim (rollout, fitness) → evolution → train (generation, run loop) → analysis.
"""
__version__ = '0.1.0'
