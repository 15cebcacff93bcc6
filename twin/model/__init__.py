"""The MuJoCo model of the axis: the MJCF builder and the callbacks that drive its tendon actuators.

:mod:`~pam_axis.twin.model.builder` writes the physical numbers of the parameter set into
``mjcf/linear_axis.xml``; :mod:`~pam_axis.twin.model.callbacks` installs the muscle force (eq. 7), pressure
(eq. 6) and valve-spool dynamics as MuJoCo's actuator callbacks and the Coulomb friction as its passive
callback: compiled (:mod:`~pam_axis.twin.model.native`, reading the per-model parameter block of
:mod:`~pam_axis.twin.model.block` and MuJoCo's structs through :mod:`~pam_axis.twin.model.layout`) or as the
readable Python reference.
"""
