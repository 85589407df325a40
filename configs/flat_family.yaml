# The flat-Earth family of periodic extremals through the locally minimizing
# orbit (Figs. 1 and 2).  The start orbit comes from configs/flat_earth.yaml,
# solved first; the family is traced both ways from it by pseudo-arclength
# continuation, through the fold (cusp in J) near M = 2.5.
name: flat_family
start:
  config: flat_earth.yaml      # relative to this file
continuation:
  direction: both
  step: 0.05
  min_step: 1.0e-5
  max_step: 0.2
  members: 200          # per branch
limits:
  mach: [2.0, 9.0]
tests: eigenvalues      # per member; H = J crossings always get the full verifier
integrator: dop853      # compiled DOP853 for the corrector and every check (verify/compiled.py)
crossings: true
