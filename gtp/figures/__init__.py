"""Figures and the HTML report: the results drawn (matplotlib for PNGs and plot(), plotly for the
report). Above the Python API, below the adapters."""
