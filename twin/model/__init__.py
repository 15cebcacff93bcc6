"""The MuJoCo model of the axis: the MJCF builder and the callbacks that drive its tendon actuators.

:mod:`~pam_axis.twin.model.builder` writes the physical numbers of the parameter set into
``mjcf/linear_axis.xml``; :mod:`~pam_axis.twin.model.callbacks` installs the muscle force (eq. 7) and pressure
dynamics (eq. 6) as MuJoCo's actuator gain, bias and dynamics callbacks.
"""
