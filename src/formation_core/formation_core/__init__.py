"""What several packages of the ground station share, with no rclpy.

- :mod:`formation_core.model`: vehicle, limit and room types with the DESIGN.md defaults
- :mod:`formation_core.separation`: the cylinder separation rule
- :mod:`formation_core.assignment`: goal assignment (Hungarian on squared distances, labelled)
- :mod:`formation_core.team`: the team description from one YAML file
- :mod:`formation_core.bspline`: B-spline evaluation (position and derivatives, one span lookup)
- :mod:`formation_core.planfile`: plan-file read/write
- :mod:`formation_core.flatness`: thrust and attitude from acceleration, actuator limits
- :mod:`formation_core.topics`: topic and service names
- :mod:`formation_core.conversions`: ROS message <-> numpy (imports messages, not rclpy)
- :mod:`formation_core.paths`: installed executables and share directories (ament index)
"""
