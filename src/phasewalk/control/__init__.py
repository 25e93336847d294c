"""Low-level control: input-output linearization as a torque QP, and its stability analysis."""

from phasewalk.control.certificate import (
    StabilityReport,
    StepCertificate,
    Verdict,
    stability_report,
)
from phasewalk.control.contact_limits import (
    CONTACT_GROUPS,
    MARGIN_NAMES,
    ContactGroup,
    ContactLimits,
    ContactMargins,
    contact_margins,
    contact_rows,
)
from phasewalk.control.linearization import (
    PinocchioTerms,
    StanceTerms,
    closed_form_law,
    gain_vector,
)
from phasewalk.control.qp import Controller, QPSolution, TorqueQP, build_qp_data
from phasewalk.control.stability import (
    ImpactRecord,
    LyapunovConstants,
    PostImpactAnalysis,
    balancing,
    certifying_constants,
    closed_loop_matrix,
    lyapunov_constants,
    post_impact_analysis,
    reset_lipschitz,
)

__all__ = [
    "CONTACT_GROUPS",
    "MARGIN_NAMES",
    "ContactGroup",
    "ContactLimits",
    "Controller",
    "ImpactRecord",
    "LyapunovConstants",
    "PinocchioTerms",
    "PostImpactAnalysis",
    "QPSolution",
    "StabilityReport",
    "StanceTerms",
    "StepCertificate",
    "TorqueQP",
    "Verdict",
    "balancing",
    "build_qp_data",
    "certifying_constants",
    "closed_form_law",
    "closed_loop_matrix",
    "ContactMargins",
    "contact_margins",
    "contact_rows",
    "gain_vector",
    "lyapunov_constants",
    "post_impact_analysis",
    "reset_lipschitz",
    "stability_report",
]
