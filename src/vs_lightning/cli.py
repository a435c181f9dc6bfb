"""One error style for every command line entry point.

The project's own errors (:class:`~vs_lightning.errors.VSLightningError`: bad files, bad
settings) print one line, ``error: <message>``, and exit with status 2 — no traceback, even
when the error was raised inside a Hydra ``instantiate`` call or a DataLoader worker, which
wrap it. Unexpected exceptions keep their traceback (they are bugs to report).

``VS_LIGHTNING_DEBUG=1`` in the environment (or ``debug=true`` on a Hydra command line)
re-raises our errors too, with the full traceback.
"""
from __future__ import annotations

import functools
import os
import sys
from typing import Any, Callable

from vs_lightning.errors import VSLightningError

EXIT_USER_ERROR = 2


def debug_enabled(cfg: Any = None) -> bool:
    """Whether full tracebacks were asked for (``VS_LIGHTNING_DEBUG=1`` or ``cfg.debug``)."""
    if os.environ.get("VS_LIGHTNING_DEBUG", "").lower() in ("1", "true", "yes"):
        return True
    try:
        return bool(cfg is not None and cfg.get("debug", False))
    except Exception:  # not a mapping
        return False


def user_error(exc: BaseException) -> VSLightningError | None:
    """Our error: ``exc`` itself or one it was raised ``from`` (Hydra's InstantiationException
    wraps the constructor's error that way), else ``None``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, VSLightningError):
            return exc
        exc = exc.__cause__
    return None


def error_line(exc: VSLightningError) -> str:
    """The one line to print. A DataLoader worker re-raises our error with the worker's whole
    traceback in the message; keep the original message only."""
    msg = str(exc)
    if "Original Traceback" in msg:
        last = [ln for ln in msg.strip().splitlines() if ln.strip()][-1]
        msg = last.split("VSLightningError: ", 1)[-1]
    return f"error: {msg}"


def report_user_error(exc: BaseException, cfg: Any = None) -> int | None:
    """Print ``exc`` as one line if it is (or wraps) our error and debug is off; returns the exit
    status to use, or ``None`` if the caller should re-raise."""
    err = user_error(exc)
    if err is None or debug_enabled(cfg):
        return None
    print(error_line(err), file=sys.stderr)
    return EXIT_USER_ERROR


def status_or_raise(exc: BaseException) -> int:
    """For a ``main(argv) -> int``'s ``except Exception as exc: return status_or_raise(exc)``:
    our error → one line, :data:`EXIT_USER_ERROR`; anything else is re-raised with its traceback."""
    status = report_user_error(exc)
    if status is None:
        raise exc
    return status


def exits_on_user_error(fn: Callable) -> Callable:
    """Decorator for an entry point ``fn(cfg_or_argv)``: our errors → one line + exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - only ours are swallowed, see report_user_error
            status = report_user_error(exc, args[0] if args else None)
            if status is None:
                raise
            sys.exit(status)

    return wrapper


#: a mandatory value of a structured config (OmegaConf's ``MISSING``, without importing it)
MISSING = "???"

#: Hydra overrides of every structured-config app: nothing is written to the working directory
#: (no outputs/<date>/ folder, no .hydra/, no log file); the working directory is not changed.
QUIET_HYDRA = ("hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=none", "hydra/hydra_logging=none")


def structured_app(name: str, schema: type, shorthand: Callable[[list[str]], list[str]] | None = None) -> Callable:
    """Decorator: ``fn(cfg)`` becomes a Hydra app on the dataclass ``schema``.

    The schema is registered in Hydra's ConfigStore as ``name`` (no YAML file needed, so it works
    from an installed package): ``key=value`` overrides are type-checked, ``--help`` and
    ``--cfg job`` work, nothing is written to the working directory (:data:`QUIET_HYDRA`), and
    our errors print one line and exit 2 (:func:`exits_on_user_error`). The returned
    ``main(argv=None)`` takes the overrides (default ``sys.argv[1:]``); ``shorthand`` may first
    rewrite them (e.g. a positional ``ROOT`` → ``root=ROOT``).
    """

    def decorate(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def checked(cfg):
            from omegaconf import OmegaConf

            missing = sorted(OmegaConf.missing_keys(cfg))
            if missing:
                raise VSLightningError(f"{name}: {', '.join(k + '=...' for k in missing)} required")
            return fn(cfg)

        @functools.wraps(fn)
        def main(argv: list[str] | None = None) -> int:
            import hydra  # here, not at import: importing the module stays light
            from hydra.core.config_store import ConfigStore

            ConfigStore.instance().store(name=name, node=schema)
            app = hydra.main(version_base="1.3", config_path=None, config_name=name)(exits_on_user_error(checked))
            args = sys.argv[1:] if argv is None else list(argv)
            if shorthand is not None:
                args = shorthand(args)
            saved = sys.argv
            sys.argv = [saved[0] if saved else name, *args, *QUIET_HYDRA]
            try:
                app()
            finally:
                sys.argv = saved
            return 0

        return main

    return decorate
