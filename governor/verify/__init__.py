"""The verifier Ω (governor.verify.omega) and its six predicates, one module each."""

from governor.verify.context import ABS_TOL, PROPOSAL_TRIGGERS, REL_TOL
from governor.verify.omega import verify, verify_all

__all__ = ["ABS_TOL", "PROPOSAL_TRIGGERS", "REL_TOL", "verify", "verify_all"]
