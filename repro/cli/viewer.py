"""The viewer command: `view` writes a Rerun recording (.rrd) of a recording and, optionally,
of a fitted skill, and can open, serve or screenshot it.

A thin shell over `repro.present.view`, imported inside the command so that ``repro --help``
stays instant.
"""

from __future__ import annotations

import os
import sys

import click

from repro.cli.group import Interrupted

__all__ = ["import_rerun_quietly", "view"]


def import_rerun_quietly() -> None:
    """Imports rerun with its Rust log lines off (unless RUST_LOG says otherwise): a failed
    write would add Rust's own ERROR and WARN lines to the command's one ``error:`` line. The
    viewer processes started later get the environment as it was."""
    if "rerun" in sys.modules or "RUST_LOG" in os.environ:
        return
    os.environ["RUST_LOG"] = "off"
    try:
        import rerun  # noqa: F401
    finally:
        del os.environ["RUST_LOG"]


def _view_creps(recording, out, skill_file, task, force) -> None:
    """`repro view` of a C-REPS recording (`repro.present.view.creps`)."""
    from repro.present.view.creps import write_creps_view

    if skill_file is not None or task is not None:
        raise ValueError(f"{recording} is a C-REPS run: it has no tasks and no skill view")
    done = write_creps_view(recording, out, overwrite=force)
    click.echo(
        f"wrote {out}: C-REPS, {done['rollouts']} rollouts, {done['updates']} updates, "
        f"{done['entities']} entities, {done['bytes'] / 1e6:.1f} MB in {done['seconds']:.1f} s"
    )


def _write(recording, out, skill_file, task, animate, force) -> None:
    """Writes the view OUT of a recording: a C-REPS run's, or a run of tasks' (with a skill)."""
    import warnings

    from repro.present import view as rview
    from repro.recording.creps import is_creps_file
    from repro.skill.analysis import analyze_run

    if is_creps_file(recording):  # a C-REPS run: its own view (no tasks, no skill)
        _view_creps(recording, out, skill_file, task, force)
    else:
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always", rview.ViewWarning)
            rec, charts, sweep = analyze_run(recording, skill_file)  # what the view draws
            summary = rview.write_view(
                rec,
                out,
                charts=charts,
                skill_sweep=sweep,
                task=task,
                animate=animate,
                overwrite=force,
            )
        for warning in summary.warnings:
            click.echo(f"warning: {warning}", err=True)
        click.echo(summary.line())


@click.command()
@click.argument("recording", type=click.Path(dir_okay=False))
@click.option(
    "--skill",
    "skill_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="A skill from `repro fit`: adds its charts, curves and a sweep of predicted throws.",
)
@click.option("--task", type=int, default=None, help="Animate every rollout of this task.")
@click.option(
    "--animate",
    type=click.Choice(["default", "final", "all", "none"]),
    default="default",
    show_default=True,
    help="Which rollouts are animated: default = each update's mean-policy throw and each "
    "task's final throw (plus every rollout of --task); all = every rollout.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default=None,
    help="The .rrd file to write. Default: RECORDING with .rrd instead of .mcap.",
)
@click.option("--spawn", is_flag=True, help="Open the native Rerun viewer on it.")
@click.option("--serve", is_flag=True, help="Serve the web viewer on 127.0.0.1 (Ctrl-C stops).")
@click.option(
    "--screenshot",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also save a headless screenshot of the default layout (needs a Vulkan driver).",
)
@click.option(
    "--theme",
    type=click.Choice(["dark", "light"]),
    default=None,
    help="With --screenshot: render it in the web viewer in this theme, in headless Chromium "
    "(needs Chromium and Playwright; slow on a CPU). Default: the native viewer (dark).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing OUT or screenshot file.")
def view(recording, skill_file, task, animate, out, spawn, serve, screenshot, theme, force):
    """Write a Rerun recording: replay the throws, PoWER's progress, the manifold, the skill.

    Writes OUT (.rrd) with a default layout (tabs Overview, PoWER, Policy, Manifold, Skill);
    docs/RECORDING.md lists every entity and timeline. Seconds for a paper-size run. Open it with
    `rerun OUT` or `rerun --serve-web OUT --bind 127.0.0.1` (printed as they run from here, e.g.
    `.venv/bin/rerun OUT` when the environment is not activated).
    """
    import importlib.util

    if importlib.util.find_spec("rerun") is None:
        raise ValueError(
            "repro view needs the Rerun SDK, which the runtime install (make demo) leaves out: "
            "pip install 'repro[view]', or make view / make setup in a clone"
        )
    from repro.core import safeio
    from repro.core.commands import command
    from repro.present import view as rview

    if not os.path.isfile(recording):
        raise FileNotFoundError(f"no such recording: {recording}")
    if skill_file is not None and not os.path.isfile(skill_file):
        raise FileNotFoundError(f"no such skill file: {skill_file}")
    if spawn and serve:
        raise ValueError("--spawn and --serve exclude each other")
    if theme and not screenshot:
        raise ValueError("--theme needs --screenshot")
    if task is not None and task < 0:
        raise ValueError(f"--task must be >= 0, got {task}")
    out = out or os.path.splitext(recording)[0] + ".rrd"
    import_rerun_quietly()
    inputs = [p for p in (recording, skill_file) if p is not None]
    safeio.check_output(out, force=force, inputs=inputs)
    if screenshot:
        if safeio.same_file(screenshot, out) or os.path.abspath(screenshot) == os.path.abspath(out):
            raise ValueError("--screenshot and --out name the same file")
        safeio.check_output(screenshot, force=force, inputs=[*inputs, out])
    if spawn and not rview.display_available():
        raise ValueError(rview.NO_DISPLAY)  # before anything is written
    _write(recording, out, skill_file, task, animate, force)
    click.echo(
        f"open it: {command('rerun', out)}   "
        f"(web: {command('rerun', '--serve-web', out, '--bind', '127.0.0.1')})"
    )
    try:
        if screenshot:
            if theme:
                rview.web_screenshot(out, screenshot, theme=theme)
            else:
                rview.screenshot(out, screenshot)
            click.echo(f"screenshot -> {screenshot}")
        if spawn:
            proc = rview.spawn_viewer(out)
            click.echo(f"native viewer started (pid {proc.pid})")
        if serve:
            web = rview.serve_web(out, bind="127.0.0.1")
            try:  # the print too: a Ctrl-C as the line appears must stop the viewer as well
                click.echo(f"serving the web viewer at {web.url} (Ctrl-C stops)")
                web.process.wait()
            except KeyboardInterrupt as exc:  # Ctrl-C (130) or SIGTERM (143), as for any command
                web.terminate()
                raise Interrupted.after(exc, "stopped the web viewer") from None
            raise rview.ViewerError(f"the web viewer exited with code {web.process.returncode}")
    except RuntimeError as exc:  # ViewerError, screenshot failures
        raise ValueError(str(exc)) from None
