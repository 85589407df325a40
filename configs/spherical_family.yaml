# The spherical-Earth family (Figs. 7 and 8), continued both ways by shooting
# from the fixed-period direct orbit of configs/spherical_direct.yaml.  Along
# it H - J changes sign twice: those free-period orbits are located to full
# precision, verified and stored under crossings/.
name: spherical_family
start:
  config: spherical_direct.yaml   # relative to this file
  fix: period            # close the start orbit at its stored period (it has H != J)
continuation:
  direction: both
  step: 0.05
  min_step: 1.0e-5
  max_step: 0.2
  members: 150           # per branch
limits:
  mach: [1.5, 12.0]
tests: eigenvalues
integrator: dop853      # compiled DOP853 for the corrector and every check (verify/compiled.py)
crossings: true
