"""How every `repro` command meets the user: one-line errors, exit codes, signals.

`ReproGroup` is the click group class of `repro.cli.main`. Every expected failure (bad config,
bad target, unreadable recording or skill file, existing output, any OSError: permission denied,
disk full, a name too long...) reaches the user as one ``error:`` line on stderr and exit code 2,
never a traceback; Ctrl-C is one line and exit code 130, SIGTERM 143. A command that wants to
say what it kept when interrupted raises `Interrupted` (see `Interrupted.after`).

`command_line` is the command as typed, stored in the provenance of what a command writes.

Imports only click and `repro.core.safeio` (the CLI's `--help` stays instant).
"""

from __future__ import annotations

import shlex
import signal
import sys
import threading

import click

from repro.core.safeio import describe_error

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "EXIT_USER_ERROR",
    "USER_ERRORS",
    "Interrupted",
    "ReproGroup",
    "command_line",
]

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, MemoryError)
"""What becomes one ``error:`` line and exit code 2 (OSError covers permission denied, disk
full, a name too long, a path under a regular file, a directory where a file is expected)."""

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM, optionally with what was kept (the message of its one line)."""

    def __init__(self, message: str = "", exit_code: int = EXIT_INTERRUPTED) -> None:
        super().__init__(message)
        self.message = message
        self.exit_code = exit_code

    @classmethod
    def after(cls, exc: BaseException, kept: str) -> Interrupted:
        """The interruption `exc` (a KeyboardInterrupt, maybe an `Interrupted` from SIGTERM)
        restated as ``<what happened>: <kept>``, with its exit code (130 unless it says)."""
        return cls(
            f"{getattr(exc, 'message', '') or 'interrupted'}: {kept}",
            getattr(exc, "exit_code", EXIT_INTERRUPTED),
        )


def _on_sigterm(signum, frame):
    raise Interrupted("terminated", EXIT_TERMINATED)


class ReproGroup(click.Group):
    """Turns the library's user errors and click's usage errors into one line and exit code 2;
    Ctrl-C into one line and exit code 130 (SIGTERM: 143)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        previous = {}
        if threading.current_thread() is threading.main_thread():
            # `ulimit -f`: a write past the limit raises OSError(EFBIG) instead of killing us
            if hasattr(signal, "SIGXFSZ"):
                previous[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.ClickException as exc:
            click.echo(f"error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("error: aborted", err=True)
            sys.exit(1)
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        if not standalone_mode:
            return code
        sys.exit(code if isinstance(code, int) else 0)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:
            message = getattr(exc, "message", "") or "interrupted"
            click.echo(f"error: {message}", err=True)
            ctx.exit(getattr(exc, "exit_code", EXIT_INTERRUPTED))
        except USER_ERRORS as exc:
            click.echo(f"error: {describe_error(exc)}", err=True)
            ctx.exit(EXIT_USER_ERROR)


def command_line() -> str:
    """The command as the user typed it (``repro run --seed 3 ...``), for provenance."""
    return shlex.join(["repro", *sys.argv[1:]])
