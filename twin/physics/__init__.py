"""The paper's physics formulas, shared by the twin and the controller's nominal model.

:mod:`~pam_axis.twin.physics.kinematics` (eq. 2-4), :mod:`~pam_axis.twin.physics.muscle` (eq. 5-7),
:mod:`~pam_axis.twin.physics.valve` (ISO 6358 flow), :mod:`~pam_axis.twin.physics.spool` (valve spool lag),
:mod:`~pam_axis.twin.physics.friction` (carriage and pivot friction).
"""
