"""Plant and closed-loop models of ilc-motion: pure numpy / scipy / python-control, no rclpy.

The bottom of the workspace: simulation (slider_sim), analysis, every learning law and
the nodes import it; it imports none of them.
"""
