"""Optimal slews: transcription (:mod:`.nlp`), guesses, refinement, verification, ``solve``."""
from attopt.mpc.slew.solution import Solution, SolveOutcome
from attopt.mpc.slew.solve import solve

__all__ = ["solve", "Solution", "SolveOutcome"]
