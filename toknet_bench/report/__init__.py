"""The report wing: a results folder for a reader.

The HTML report (:mod:`.build`, :mod:`.data`; the figures of the index :mod:`.figures`, of
the run pages :mod:`.run_figures`, the performance profiles :mod:`.profile_figures`, the
scaling page :mod:`.scaling_page`; jinja2 + plotly.js, fully offline), the paper's claims
beside the measured figures (:mod:`.claims`) and what changed between two folders
(:mod:`.compare`).

Imports: ``results`` only: it reads results, nothing else.
"""

from .build import build_report
from .downsample import downsample, minmax_indices

__all__ = ["build_report", "downsample", "minmax_indices"]
