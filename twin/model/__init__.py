"""The MuJoCo model of the axis: the MJCF builder and the MJCF files.

:mod:`~pam_axis.twin.model.builder` writes the physical numbers of the parameter set into
``mjcf/linear_axis.xml``; :mod:`~pam_axis.twin.model.mjcf_files` finds the files. What drives the model's
actuators while it steps (the callbacks and their native glue) is in :mod:`pam_axis.twin.actuators`.
"""
