"""The indirect half: the Hamiltonian system, shooting, second-order sufficiency tests, families."""
