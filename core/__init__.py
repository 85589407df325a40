"""The shared layer under both halves: the stored orbit and its LGR grid, run records,
atomic output, interrupts, config checking, CLI plumbing and plotting helpers.

It imports nothing else of this project: problems, transcription, verify, families and
sweeps all stand on it.
"""
