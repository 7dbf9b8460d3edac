"""Reading netsim MCAP logs back as records and columns (used by analysis and replay)."""

from netsim.log.reader import LogFormatError, RunLog, open_log, to_record

__all__ = ["LogFormatError", "RunLog", "open_log", "to_record"]
