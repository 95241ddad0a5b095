"""The gait fusion node and its path CDR codec."""

from gait_fusion.ros.path_cdr import ENCAPSULATION, path_cdr

__all__ = ["ENCAPSULATION", "path_cdr"]
