"""The MJCF files of the axis: ``linear_axis.xml`` (the axis alone) and ``scene.xml`` (floor, light, camera)."""
