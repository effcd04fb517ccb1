"""The ``ddg`` command. Subcommands are dataclasses (tyro builds the CLI from their fields).

Every subcommand has ``--help``; those that print results take ``--json``. Errors that ddg raises on
purpose (:class:`ddg.DdgError`) print one line, ``ddg: error: ...``, and exit with status 2.
"""

from __future__ import annotations

import sys
from typing import Annotated, Union

import tyro

from ddg._commands.demo import Demo
from ddg._commands.demos import DemoRecord, LearnGm
from ddg._commands.eval_em import EvalEm
from ddg._commands.eval_gea import EvalGea
from ddg._commands.eval_gm import EvalGm
from ddg._commands.generate import Generate
from ddg._commands.objects import Objects
from ddg._commands.pretrain_trunk import PretrainTrunk
from ddg._commands.propose import Propose
from ddg._commands.record import Record
from ddg._commands.scene import SceneCommand
from ddg._commands.simulate import Simulate
from ddg._commands.store import Compact, ExportDdg, ImportDdg, Query, Stats
from ddg._commands.train_em import TrainEm
from ddg.errors import DdgError

__all__ = ["main"]

Command = Union[  # noqa: UP007 (tyro reads the Annotated members of a typing.Union)
    Annotated[Demo, tyro.conf.subcommand("demo")],
    Annotated[DemoRecord, tyro.conf.subcommand("demo-record")],
    Annotated[EvalEm, tyro.conf.subcommand("eval-em")],
    Annotated[EvalGea, tyro.conf.subcommand("eval-gea")],
    Annotated[EvalGm, tyro.conf.subcommand("eval-gm")],
    Annotated[Generate, tyro.conf.subcommand("generate")],
    Annotated[LearnGm, tyro.conf.subcommand("learn-gm")],
    Annotated[Objects, tyro.conf.subcommand("objects")],
    Annotated[PretrainTrunk, tyro.conf.subcommand("pretrain-trunk")],
    Annotated[Propose, tyro.conf.subcommand("propose")],
    Annotated[Record, tyro.conf.subcommand("record")],
    Annotated[SceneCommand, tyro.conf.subcommand("scene")],
    Annotated[Simulate, tyro.conf.subcommand("simulate")],
    Annotated[Stats, tyro.conf.subcommand("stats")],
    Annotated[Query, tyro.conf.subcommand("query")],
    Annotated[Compact, tyro.conf.subcommand("compact")],
    Annotated[ImportDdg, tyro.conf.subcommand("import-ddg")],
    Annotated[ExportDdg, tyro.conf.subcommand("export-ddg")],
    Annotated[TrainEm, tyro.conf.subcommand("train-em")],
]


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ddg`` console script; returns the exit status."""
    cmd = tyro.cli(
        Command,
        args=argv,
        prog="ddg",
        description="ddg: dexterous grasping of novel objects from a single view.",
        config=(tyro.conf.OmitSubcommandPrefixes,),
    )
    try:
        status = cmd.run()
    except DdgError as e:
        print(f"ddg: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ddg: interrupted; re-run the same command to resume", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
