"""Readers of calibrated photo collections (camera models plus images)."""

from .colmap import ViewRecord, read_colmap

__all__ = ["ViewRecord", "read_colmap"]
