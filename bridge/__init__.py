"""The link between a controller and a rig: one UDP wire protocol and the two ends pam-axis provides.

- :mod:`pam_axis.bridge.protocol` - the datagram layouts of ``docs/protocol.md`` and their checks;
- :mod:`pam_axis.bridge.link` - a UDP endpoint bound to one peer, with the counters of what it dropped;
- :mod:`pam_axis.bridge.pacing` - the wall-clock pace of a loop and what the process can do for it;
- :mod:`pam_axis.bridge.timing` - the deadline figures both ends report;
- :mod:`pam_axis.bridge.rig` - the twin as a rig (``pam-axis serve``);
- :mod:`pam_axis.bridge.client` - the controller on a rig (``pam-axis control``).
"""
