"""dcl_sym: CasADi symbolic design, machine verification and code generation for the
double closed-loop motion/force controller of a nonholonomic wheeled mobile robot."""

from .claims import Check, Claim, all_claims
from .params import PARAM_NAMES, Gains, RobotParams, param_vector
from .report import design_ok, run, write_reports
from .verify import ClaimResult, VerifyOptions, verify_claim

__all__ = [
    "PARAM_NAMES",
    "Check",
    "Claim",
    "ClaimResult",
    "Gains",
    "RobotParams",
    "VerifyOptions",
    "all_claims",
    "design_ok",
    "param_vector",
    "run",
    "verify_claim",
    "write_reports",
]

__version__ = "0.1.0"
