# The family of the thrust-lapse variant (problems/thrust_lapse.py, k = 0.02), continued
# both ways from the free-period optimum of thrust_lapse.yaml, with its H = J orbits
# verified like the paper's.
name: thrust_lapse_family
start:
  config: thrust_lapse.yaml
continuation:
  direction: both
  step: 0.05
  max_step: 0.2
  members: 150
limits:
  label: [2.0, 12.0]
integrator: dop853
crossings: true
