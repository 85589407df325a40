"""The verdict: a pure function of what the tests found.

  locally_minimizing  every sufficient condition (i)-(v) holds, and the direct
                      reduced Hessian (if computed) does not contradict it;
  not_minimizing      a necessary condition fails (Pontryagin's switching law,
                      transversality, Legendre-Clebsch, J_riri < 0 along a bounded
                      periodic Riccati field, or a converged descent direction of the
                      direct second variation);
  inconclusive        anything else: shooting did not converge, a sufficient
                      condition fails without a proof of the contrary, or the
                      paper's sufficiency theory does not apply to the problem (an
                      active constraint, a boundary that is not periodic, design
                      parameters); a positive definite direct reduced Hessian is
                      then reported as support, never as a proof.
"""
from __future__ import annotations

VERDICTS = ("locally_minimizing", "not_minimizing", "inconclusive")


def verdict_of(converged: bool, message: str, necessary_failures: list, failed_sufficient: list,
               not_applicable: list, direct_positive: bool | None,
               closed_by: str = "shooting") -> tuple:
    """(verdict, reason).

    Parameters
    ----------
    converged : bool
        The extremal was closed (shooting, or the direct re-solve).
    necessary_failures : list of str
        Necessary conditions that fail, each a sentence.
    failed_sufficient : list of str
        Names of the sufficient conditions that fail.
    not_applicable : list of str
        Why the paper's sufficient conditions do not apply (empty when they do).
    direct_positive : bool or None
        The direct reduced Hessian is positive definite on both meshes (None: not run).
    closed_by : str
        What closes the extremal ("shooting", or "the direct re-solve"), for the reason.
    """
    support = ("; the direct reduced Hessian is positive definite on both meshes, which supports "
               "but does not prove a minimum")
    undecided = ("; the direct reduced Hessian is not positive definite on both meshes, nor has it "
                 "a converged descent direction (a direction of ~zero curvature, such as a "
                 "continuum of optima)")
    if not converged:
        return "inconclusive", f"{closed_by} did not converge: {message}"
    if necessary_failures:
        return "not_minimizing", "; ".join(necessary_failures)
    if not_applicable:
        reason = "the paper's sufficient conditions do not apply: " + "; ".join(not_applicable)
        return "inconclusive", reason + (support if direct_positive else
                                         undecided if direct_positive is False else "")
    if not failed_sufficient:
        if direct_positive is False:
            return "inconclusive", ("conditions (i)-(v) hold but the direct reduced Hessian is not "
                                    "positive definite")
        return "locally_minimizing", "conditions (i)-(v) hold" + (
            "; the direct reduced Hessian is positive definite" if direct_positive else "")
    reason = "sufficient condition(s) fail: " + ", ".join(failed_sufficient)
    return "inconclusive", reason + (support if direct_positive else "")
