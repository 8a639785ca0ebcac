"""A launcher lists the jobs it launches, one log line each: a 5000-job sweep would
print 5000 lines before its first result. The first MAX_LISTED are listed, then a
count; a store's password is not listed."""
from __future__ import annotations

import logging
import re

from ..config.tracking import without_password

MAX_LISTED = 20
_JOB_LINE = re.compile(r"\t#(\d+) : ")  # how Hydra's launchers list a job: "\t#<index in batch> : <overrides>"


class FirstJobsListed(logging.Filter):
    """On a launcher's logger: its job lines past the first MAX_LISTED of a batch of
    ``total`` become one ``... and N more`` line."""

    def __init__(self, total: int):
        super().__init__()
        self.total = total

    def filter(self, record: logging.LogRecord) -> bool:
        m = _JOB_LINE.match(record.getMessage())
        if m is None:
            return True
        if int(m.group(1)) < MAX_LISTED:  # a PostgreSQL store's URI is listed without its password
            record.msg, record.args = without_password(record.getMessage()), ()
            return True
        if int(m.group(1)) == MAX_LISTED:
            record.msg, record.args = f"\t... and {self.total - MAX_LISTED:,} more jobs", ()
            return True
        return False
