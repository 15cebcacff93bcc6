"""Gauss-Newton real-time iteration (RTI) on a stage-cost problem: the ``method = "rti"`` controller.

- :mod:`~pam_axis.control.rti.riccati` - Riccati factorisation and solve of the equality-constrained LQ;
- :mod:`~pam_axis.control.rti.qp` - the box-constrained OCP-QP by a primal-dual interior point on top of it;
- :mod:`~pam_axis.control.rti.controller` - the RTI controller (one QP per sample, warm-started by the shift).
"""
