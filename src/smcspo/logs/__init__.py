"""Run logs in the formats the field reads: MCAP (:mod:`smcspo.logs.mcap_log`), and the
conversion of a run folder between MCAP, CSV and Parquet (:mod:`smcspo.logs.export`)."""

from smcspo.logs.mcap_log import CHANNELS, McapLog, McapContents, read_mcap

__all__ = ["CHANNELS", "McapContents", "McapLog", "read_mcap"]
