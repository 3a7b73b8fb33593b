"""gtp: design and robustness analysis for generalized-topology-pursuit formations."""

__version__ = "0.2.0"
