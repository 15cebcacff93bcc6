"""The MJCF files of the axis: ``linear_axis.xml`` (the axis) and ``scene.xml`` (floor, light, camera)."""
