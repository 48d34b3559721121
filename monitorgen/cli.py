"""Command line: one click command per verb, each a thin wrapper that parses arguments into a typed
config and hands it to the component that does the work.

Errors a user can cause surface as ``Error: <one line>`` and exit status 2 (see :mod:`monitorgen.errors`).
"""

from __future__ import annotations

import sys

import click

from .errors import MonitorgenError


class _Group(click.Group):
    """Turns :class:`MonitorgenError` (and a bad value found late) into one line and exit status 2."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except MonitorgenError as e:
            click.echo(f"Error: {e}", err=True)
            sys.exit(e.exit_code)
        except KeyboardInterrupt:
            click.echo("Interrupted; re-run the same command to resume.", err=True)
            sys.exit(130)


@click.group(cls=_Group)
@click.version_option(package_name="monitorgen")
def main() -> None:
    """Monitor-background training data for transparent objects, and the EfficientPPS network."""


# --- commands are added below, one per verb -------------------------------------------------------


if __name__ == "__main__":
    main()
