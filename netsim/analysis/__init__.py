"""Run summaries and analysis, computed from records."""

from netsim.analysis.summary import ROWS, RunSummary, Summarizer, jain

__all__ = ["ROWS", "RunSummary", "Summarizer", "jain"]
