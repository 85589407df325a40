# How the fuel saving of the periodic cruise over steady cruise depends on the engine
# and the drag polar: the flat-Earth case of flat_earth.yaml over the maximum thrust
# T_max (lb) and the induced-drag factor K, 11 x 6 = 66 points, each solved (warm-started
# from its nearest finished neighbour) and verified.  The Mach box [4, 10] of the base
# config stays in place; where it binds, the point is not an extremal of the paper's
# problem and verify says so.
name: sweep_tmax_k
base: flat_earth.yaml
grid:
  T_max: [40000, 60000, 11]
  K: [0.6, 1.0, 6]
verify: true
