"""The direct half: LGR collocation of periodic orbits, stored solutions and the optimize command."""
