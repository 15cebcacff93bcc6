"""What drives the twin's tendon actuators while MuJoCo steps: the plant's runtime physics.

:mod:`~pam_axis.twin.actuators.callbacks` installs the muscle force (eq. 7), pressure (eq. 6) and valve-spool
dynamics as MuJoCo's actuator callbacks and the Coulomb friction as its passive callback: compiled
(:mod:`~pam_axis.twin.actuators.native`, reading the per-model parameter block of
:mod:`~pam_axis.twin.actuators.block` and MuJoCo's structs through :mod:`~pam_axis.twin.actuators.layout`)
or as the readable Python reference. The MJCF builder is in :mod:`pam_axis.twin.model`.
"""
