"""The HTML report of a results folder (jinja2 + plotly.js, fully offline)."""

from .build import build_report
from .downsample import downsample, minmax_indices

__all__ = ["build_report", "downsample", "minmax_indices"]
