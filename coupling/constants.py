"""Physical constants and the defaults every part shares, in one place (SI units).

Each is the paper's value or the experiment's; the case tables (coupling/run/case.py) take
their defaults from here, and so do the kernels' parameter sets.
"""

#: Atmospheric pressure at the open rim [Pa].
P_ATM_PA = 101325.0
#: Density of the glass beads [kg/m^3] (paper VI: 2.6 g/cm^3).
RHO_GLASS_KG_M3 = 2600.0
#: Cutoff of the 3D solid fraction in Carman-Kozeny (paper IV.A: rho_min = 0.25).
RHO_MIN_3D = 0.25
#: The same cutoff as a 2D area fraction, rho_2D = (3/2) rho_3D (paper IV.A): 0.375.
RHO_MIN_2D = 1.5 * RHO_MIN_3D
