# The two-period family of the flat Earth (mentioned in the paper's Sec. V,
# from its Ref. 23): it branches off the single-period family where a pair of
# monodromy eigenvalues passes through -1.  Run `family configs/flat_family.yaml`
# first; this config locates that period-doubling point on the stored family
# (by bisection on the eigenvalue), switches to the new branch along the
# second null vector of the doubled orbit's shooting Jacobian, and continues it.
name: flat_period2_family
start:
  period_doubling: ../runs/flat_family/family.npz   # relative to this file: runs/ under the project root
  event: 0              # the first period-doubling point of that family
  epsilon: 0.01         # first step onto the new branch
continuation:
  step: 0.05
  min_step: 1.0e-5
  max_step: 0.2
  members: 120
limits:
  mach: [2.0, 9.0]
tests: eigenvalues
integrator: dop853
