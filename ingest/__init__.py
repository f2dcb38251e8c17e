"""Ingest: recorded drives (ROS1/ROS2 bags, MCAP, image folders, videos) in, frame batches out."""
from ingest.frame import Frame, WorkUnit

__all__ = ["Frame", "WorkUnit"]
