"""evopolctl: policy search with evolving spline parametrizations on the compliant humanoid COMAN."""

__version__ = "0.1.0"
