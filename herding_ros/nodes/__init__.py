"""Thin rclpy nodes, one file per executable; parameters generated from the core dataclasses."""
