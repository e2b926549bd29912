"""structlog set-up: one JSON object per event on stderr (journald keeps it under systemd)."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from typing import Any

import structlog

_configured = False


def configure(level: int = logging.INFO) -> None:
    global _configured
    if _configured:
        return
    structlog.configure(
        processors=[
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.JSONRenderer(),
        ],
        wrapper_class=structlog.make_filtering_bound_logger(level),
        logger_factory=structlog.PrintLoggerFactory(file=sys.stderr),
        cache_logger_on_first_use=True,
    )
    _configured = True


_WARN = {"fault", "overrun", "handler_error", "subscriber_dropped", "metrics_error",
         "realtime", "actuator_check_off"}


def event_logger(component: str) -> Callable[..., None]:
    """A `log(event, **fields)` callable; faults and overruns are logged as warnings."""
    configure()
    logger = structlog.get_logger(component=component)

    def log(event: str, **fields: Any) -> None:
        (logger.warning if event in _WARN else logger.info)(event, **fields)

    return log
