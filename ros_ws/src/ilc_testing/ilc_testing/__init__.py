"""Test helpers shared by the workspace packages' tests (no rclpy, no workspace package).

``pytest_setup``: what every package's ``test/conftest.py`` imports (markers, localhost
discovery); ``law_helpers``: the law tests' exact-model iteration and textbook model file.
"""
