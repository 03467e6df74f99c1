"""`ease track`: closed-loop active tracking -- run episodes, train a policy, evaluate policies."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import click

from .common import (
    LOG,
    InputError,
    check_run_output,
    check_seeds,
    distinct_files,
    env_id,
    handle_errors,
    interactive,
    progress,
    quiet,
    refuse_group_options,
    say,
)
from .hardware import SEED, head_options, motion_options, refuse_given, run_device, track_calibrate

SIM_ONLY = ("episodes", "seed")  # options of `ease track` that only the simulator has a use for
LEARNED = ("ease", "hybrid", "supervised")  # the DQN policies `ease track train` makes
POLICY_HELP = ("ease | hybrid | supervised (the shipped DQNs), greedy, mil, camshift, kcf, csrt, mosse, tld, "
               "random, still, oracle, or a policy file from `ease track train`")


def build_policy(spec: str, encoder: str):
    """A policy by name (any case: Greedy is greedy) or from a policy file; a learned one must match the encoder.
    Its ``name`` (set by ``make_policy``, the one place that resolves it) is what every table, JSON object and
    episode line calls it: a registered name in its own case, a file by its path as typed."""
    from ..track.policies import FILE_LOADERS, make_policy, policy_name
    from ..track.policies.learned import SHIPPED

    learned = policy_name(spec) in SHIPPED or Path(spec).suffix.lower() in FILE_LOADERS
    return make_policy(spec, encoder=encoder) if learned else make_policy(spec)


def adopted_encoder(ctx, specs: list[str], encoder: str) -> str:
    """--encoder as given; left at its default, the one encoder every policy file among ``specs`` was trained on
    (a policy trained with --encoder tiny runs with tiny without saying so again), else the default."""
    from click.core import ParameterSource

    from ..track.dqn import load_dqn
    from ..track.policies import PolicyError, policy_name
    from ..track.policies.learned import SHIPPED

    shipped = [s for s in specs if policy_name(s) in SHIPPED]
    trained = {"lite0": shipped[0]} if shipped else {}  # the shipped DQNs run on lite0
    for spec in filter(None, map(policy_file, specs)):
        try:
            trained.setdefault(load_dqn(spec)[1].encoder, spec)
        except PolicyError:
            continue  # not a policy: build_policy says so, in its one wording
    if len(trained) > 1:  # no --encoder serves them all: each file's own hint would send the user to the other's
        said = ", ".join(f"{spec} on {enc}" for enc, spec in trained.items())
        raise InputError(f"the policies were trained on different encoders ({said}): one run uses one encoder; "
                         "give them to separate runs")
    if ctx.get_parameter_source("encoder") != ParameterSource.DEFAULT:
        return encoder  # typed (or from a config file): a file trained on another one is refused, in one wording
    if len(trained) == 1 and (other := next(iter(trained))) != encoder:
        LOG.info(f"encoder {other}: the one {trained[other]} was trained on")
        rest = [s for s in specs if s != trained[other]]
        if rest:  # a baseline beside it runs on that encoder too, and its figures would not be its usual ones
            LOG.warning(f"{', '.join(rest)} {'run' if len(rest) > 1 else 'runs'} on encoder {other} too (the one "
                        f"{trained[other]} was trained on), not {encoder}: give --encoder {encoder} to a separate run "
                        "for the usual figures")
        return other
    return encoder


def policy_file(spec: str) -> str | None:
    """``spec`` when it names an existing file (a policy file: an input no output may write over), else None."""
    from ..track.policies import POLICIES, policy_name

    return spec if policy_name(spec) not in POLICIES and Path(spec).is_file() else None


def build_perceiver(encoder: str, predictor=None):
    from ..core.pipeline import Perceiver, PerceptionConfig

    return Perceiver(PerceptionConfig(encoder=encoder, predictor=predictor))


def check_predictor(predictor, used: bool, encoder: str) -> None:
    """--predictor is read before anything runs or is written, so that a file that cannot serve is one line
    whether or not this run needs it; one that no policy here reads, with the events off, is said to be unused."""
    if not predictor:
        return
    from ..core.predictor import load_predictor

    load_predictor(predictor, encoder)
    if not used:
        LOG.warning(f"--predictor {predictor}: not used (no policy here reads the predictor, and --no-events)")


def episode_predictor(pol, predictor):
    """What an episode of ``pol`` starts from beyond the perceiver's predictor: the policy file's own, unless
    --predictor (the perceiver's then) overrides it."""
    return getattr(pol, "predictor", None) if predictor is None else None


def say_run(pol, eid: str, seed: int, episodes: int, steps: int, encoder: str, predictor, events: bool) -> None:
    """-v: what a run of ``pol`` on ``eid`` is about to do, and which predictor its episodes start from."""
    if predictor:
        start = str(predictor)
    elif episode_predictor(pol, predictor) is not None:
        start = "the policy file's own"
    else:
        start = "the shipped one" if encoder != "tiny" else "persistence (the tiny encoder has no shipped predictor)"
    LOG.info(f"policy {pol.name} on {eid}: {f'seed {seed}' if episodes == 1 else f'seeds {seed}-{seed + episodes - 1}'}, {steps} steps at most; encoder {encoder}, "
             f"predictor {start}; events {'on' if events else 'off'}")


@click.group(invoke_without_command=True)
@click.option("--sim", "sim_env", metavar="ENV", help="Simulator environment: Room, City or UrbanCity, optionally with a level -L0..-L4 (Room means Room-L0).")
@click.option("--policy", default="ease", show_default=True, help=POLICY_HELP)
@click.option("--episodes", type=click.IntRange(1, None), default=1, show_default=True,
              help="Episodes to run, seeds SEED, SEED+1, ... (--sim only).")
@click.option("--seed", type=SEED, default=10_000, show_default=True,
              help="Seed of the first episode (test seeds start at 10000; --sim only).")
@click.option("--steps", type=click.IntRange(1, None), default=None,
              help="Step cap of an episode [500; on a device: until Ctrl-C or the camera's end].")
@click.option("-o", "--output", "--out", "out_dir", type=click.Path(file_okay=False),
              help="Per episode: segments.csv and keyframes (as `ease summarize`); an earlier run's episode folders "
                   "there are replaced.")
@click.option("--record", type=click.Path(), help="Video of the run: the agent's view with alpha and u_t beside the scene.")
@click.option("--json", "as_json", is_flag=True,
              help="One JSON object per episode on stdout (on a device: one for the run, at its end).")
@click.option("--encoder", type=click.Choice(["lite0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped) or tiny (untrained, for tests).")
@click.option("--predictor", type=click.Path(dir_okay=False, exists=True), help="Initial event predictor [the policy's own, else the shipped one].")
@click.option("--no-events", is_flag=True, help="Track only: skip the event segmentation (faster for the baselines).")
@head_options
@motion_options
@click.pass_context
@handle_errors
def track(ctx, sim_env, policy, episodes, seed, steps, out_dir, record, as_json, encoder, predictor, no_events, device, camera,
          **hardware):
    """Closed-loop active tracking: the camera follows what it finds surprising, and segments what it sees.

    \b
    Examples:
    ease track --sim Room --policy ease --episodes 5
    ease track --sim City --policy mil --record run.mp4
    ease track train --sim Room-L4 --policy ease -o my_policy.pt
    ease track eval --policy ease,greedy,mil --envs Room,City,UrbanCity --episodes 20
    ease track --device /dev/ttyUSB0 --camera 0 --policy ease     a real camera on a pan/tilt head
    """
    if ctx.invoked_subcommand is not None:
        refuse_group_options(ctx)
        return
    if out_dir and no_events:  # --out holds what the events make: there would be nothing to write
        raise InputError(f"--out {out_dir} writes segments and keyframes, which come from the events: drop --no-events or --out")
    if device or camera:
        if sim_env:
            raise InputError("--sim and --device/--camera exclude each other: track in the simulator or on hardware")
        refuse_given(ctx, SIM_ONLY, "--sim")
        run_device(policy=policy, encoder=lambda: adopted_encoder(ctx, [policy], encoder), predictor=predictor, steps=steps, out_dir=out_dir, record=record,
                   no_events=no_events, as_json=as_json, device=device, camera=camera, **hardware)
        return
    refuse_given(ctx, hardware, "--device and --camera")  # every hardware option, each only when given
    steps = steps or 500
    from ..io.outputs import SummaryWriter, check_video_file, plural, prepare_folder, refuse_folder
    from ..track.evaluate import run_episode, summarize
    from ..track.intrinsic import reading_of
    from ..track.overlay import RunRecorder

    if not sim_env:
        raise InputError("say where to track: --sim ENV in the simulator (see `ease sim list`), or --device PORT --camera SRC "
                         "on a pan/tilt head (docs/hardware.md)")
    for option, value, what in (("--sim", sim_env, "environment"), ("--policy", policy, "policy")):
        if "," in value and not Path(value).exists():
            raise InputError(f"{option} {value}: one {what} at a time here; `ease track eval --policy P,Q --envs A,B` "
                             "runs several")
    eid = env_id(sim_env)
    check_seeds(seed, episodes)
    distinct_files({"--out": out_dir, "--record": record}, {"--policy": policy_file(policy), "--predictor": predictor})
    encoder = adopted_encoder(ctx, [policy], encoder)
    pol = build_policy(policy, encoder)
    events = not no_events
    check_predictor(predictor, events or pol.needs_perception, encoder)
    if record:
        refuse_folder(record, "run.mp4")
        check_video_file(record)
    if out_dir:
        prepare_folder(out_dir, typed=True)
    say_run(pol, eid, seed, episodes, steps, encoder, predictor, events)
    started = time.perf_counter()
    perceiver = build_perceiver(encoder, predictor) if (events or pol.needs_perception) else None
    initial = episode_predictor(pol, predictor)
    recorder = RunRecorder(record, location=reading_of(pol)) if record else None
    if out_dir:  # the folder holds this run: an earlier run's episodes go (only what this command writes)
        _drop_earlier_episodes(Path(out_dir))
    results = []
    writer = None  # the open episode's summary, if any
    so_far = None  # the open episode's figures so far
    try:
        with progress(f"{policy} on {eid}", episodes * steps, interactive()) as advance:
            for k in range(episodes):
                s = seed + k
                folder = Path(out_dir) / episode_folder(eid, s) if out_dir else None
                # segments.csv too, row by row: Ctrl-C keeps the open episode's
                writer = SummaryWriter(folder, f"{eid} seed {s}", segments=True) if out_dir else None

                so_far = {"env": eid, "policy": pol.name, "seed": s, "reward": 0.0, "length": 0, "success": False,
                          "boundaries": [] if events else None, "partial": True}  # what --json prints if Ctrl-C ends this episode

                def on_step(step, env, s=s, so_far=so_far):
                    # the frame first, then the count: a Ctrl-C while the frame is drawn (nearly all of this call's
                    # time) leaves the partial line's length and the recording agreeing (frames 0 .. length)
                    if recorder:
                        recorder.add(step, env, f"seed {s}")
                    so_far["reward"] += step.reward
                    so_far["length"] = step.t
                    # reached the step cap (without losing the target): a success, as run_episode scores it, also
                    # when Ctrl-C comes after the last step (while the events are closed and scored)
                    so_far["success"] = bool(step.truncated and not step.terminated)
                    if step.t > 0:  # the bar counts steps (the first frame is the reset's): --steps per episode
                        advance(1)

                def on_segment(seg, writer=writer, so_far=so_far):
                    if seg.start_frame > 0:
                        so_far["boundaries"].append(seg.start_frame)
                    if writer is not None:
                        writer.add(seg)

                try:
                    ep = run_episode(eid, pol, perceiver, s, max_steps=steps, events=events, keep_keyframes=bool(out_dir),
                                     on_step=on_step, on_segment=on_segment, predictor=initial,
                                     on_signal=writer.add_signal if writer is not None else None)  # its timeline.png
                finally:
                    if writer:
                        writer.close()
                results.append(ep)
                advance(max(0, steps - ep.length))  # an episode that lost its target ended early: the bar goes on from its end
                so_far = writer = None  # between episodes nothing is open
                if as_json:
                    click.echo(json.dumps(ep.record()))
    except KeyboardInterrupt:
        partial = as_json and so_far is not None and so_far["length"] > 0
        if partial:  # the open episode, marked partial, as `ease segment --json` does
            click.echo(json.dumps(so_far | {"reward": round(so_far["reward"], 4)}))
        kept = ([f"{record} (the run so far)"] if record else []) + \
               (["the open episode's partial JSON line on stdout"] if partial else []) + \
               ([f"{Path(out_dir) / 'episodes.jsonl'} ({plural(len(results), 'finished episode')})"] if out_dir and results else []) + \
               ([f"the open episode's segments ({writer.segments.rows}) and keyframes in {writer.folder}"]
                if out_dir and writer is not None and writer.entries else [])
        raise KeyboardInterrupt("ease: interrupted" + ("; kept " + ", ".join(kept) if kept else "")) from None
    finally:
        if recorder:
            recorder.close()
        if out_dir and results:
            with open(Path(out_dir) / "episodes.jsonl", "w") as fh:
                for ep in results:
                    fh.write(json.dumps(ep.record()) + "\n")
    took = time.perf_counter() - started
    done = sum(ep.length for ep in results)
    LOG.info(f"{plural(len(results), 'episode')}, {done} steps in {took:.1f} s ({done / max(took, 1e-9):.1f} steps/s)")
    if not as_json:
        _print_episodes(results, summarize(results))
        for path, what in ((record, "run video"), (out_dir, "segments and keyframes")):
            if path:
                say(f"{what}: {path}", err=True)


def episode_folder(eid: str, seed: int) -> str:
    """The name of an episode's folder under --out: ``Room-L0-v0-seed10000``."""
    return f"{eid.split('/')[-1]}-seed{seed}"


EPISODE_FILES = ("segments.csv", "summary.csv", "index.html", "contact_sheet.jpg", "timeline.png")  # what a run writes in one
KEYFRAME = re.compile(r"segment_\d{4,}_frame_\d{6,}\.jpg")  # and in its keyframes/


def _drop_earlier_episodes(out_dir: Path) -> None:
    """A run into a folder that holds an earlier one replaces it, as `ease summarize` does: in each
    earlier episode folder (named as ``episode_folder`` names them, any environment and seed) the files
    that this command writes are removed, and the folder goes when that leaves it empty; so does the
    earlier ``episodes.jsonl``.  Nothing else is touched: not a file of the user's, nor a folder named
    otherwise."""
    from ..track import ENV_IDS

    envs = {e.split("/")[-1] for e in ENV_IDS}
    for folder in sorted(out_dir.iterdir()):
        env, sep, seed = folder.name.rpartition("-seed")
        if not (sep and env in envs and seed.isdigit() and seed.isascii()) or folder.is_symlink() or not folder.is_dir():
            continue
        keyframes = folder / "keyframes"
        if keyframes.is_dir() and not keyframes.is_symlink():
            for f in keyframes.iterdir():
                if KEYFRAME.fullmatch(f.name) and f.is_file() and not f.is_symlink():
                    f.unlink()
            _remove_if_empty(keyframes)
        for name in EPISODE_FILES:
            if (folder / name).is_file() and not (folder / name).is_symlink():
                (folder / name).unlink()
        _remove_if_empty(folder)
    listed = out_dir / "episodes.jsonl"
    if listed.is_file() and not listed.is_symlink():
        listed.unlink()


def _remove_if_empty(folder: Path) -> None:
    try:
        folder.rmdir()
    except OSError:  # something of the user's is in it: it stays
        pass


def _fmt(x, digits=3):
    return "" if x is None or x != x else f"{x:.{digits}f}"


def _print_episodes(results, summary):
    from rich import box
    from rich.console import Console
    from rich.table import Table

    # fits 80 columns (the JSON and --out have every field): SR reached the step cap; F1 strict and relaxed; the
    # events of each episode on a row per Seg. mode: Mode 1 (L_E), and Mode 2 (the controller's hidden state)
    # on a row below it for the policies that have one (the DQNs).  The run's one policy is named in the title,
    # as typed (a file's path can be long: a column of it would push the table past 80 columns)
    events = any(e.scores for e in results)
    policies = ", ".join(dict.fromkeys(e.policy for e in results))
    t = Table(title=f"{len(results)} episode(s) of {policies}", caption="SR reached the step cap; F1, F1 rel: strict and relaxed" +
              (";\nevents: Mode 1 from L_E, Mode 2 from the DQN's hidden state" if events else ""),
              box=box.SIMPLE_HEAD, pad_edge=False, padding=0)
    for c in ("env", "seed", "AR", "AL", "SR", "events", "bounds", "F1", "F1 rel", "MoF", "IoU"):
        t.add_column(c, justify="right", no_wrap=True)

    def scores(m):
        return _fmt(m.get("strict_f1"), 2), _fmt(m.get("relaxed_f1"), 2), _fmt(m.get("mof"), 2), _fmt(m.get("iou"), 2)

    for e in results:
        m1, m2 = e.scores.get("mode1"), e.scores.get("mode2")
        t.add_row(e.env.split("/")[-1].removesuffix("-v0"), str(e.seed), f"{e.reward:.1f}", str(e.length),
                  "yes" if e.success else "no", "Mode 1" if m1 is not None else "",
                  str(len(e.boundaries)) if m1 is not None else "–", *scores(m1 or {}))  # –: not looked for (--no-events)
        if m2 is not None:
            t.add_row("", "", "", "", "", "Mode 2", str(len(e.mode2_boundaries)), *scores(m2))
    if not quiet():
        Console().print(t)
    if len(results) > 1:
        say(f"AR {summary['reward_mean']:.1f} ± {summary['reward_std']:.1f}, AL {summary['length_mean']:.0f} ± "
                   f"{summary['length_std']:.0f}, success {summary['success_rate']:.0%}")


@track.command("train")
@click.option("--sim", "sim_env", default="Room-L4", show_default=True, metavar="ENV",
              help="Where to train; several, comma-separated (Room-L4,City-L4), share the parallel simulators in turn.")
@click.option("--policy", "kind", type=click.Choice(LEARNED, case_sensitive=False), default="ease", show_default=True,
              help="ease: intrinsic reward only; hybrid: intrinsic + the simulator's; supervised: the simulator's only.")
@click.option("-o", "--output", required=True, type=click.Path(), help="policy.pt (log CSV and curve PNG beside it).")
@click.option("--steps", type=click.IntRange(1, None), default=None,
              help="Environment steps, rounded up to a multiple of the parallel simulators [DQNConfig.total_steps; "
                   "on --resume: the saved run's].")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Training seed (episode seeds SEED * 1,000,003 + k).")
@click.option("--resume", is_flag=True,
              help="Go on from the checkpoint of -o's run with the saved run's settings; only --steps and --set log_every=N / "
                   "checkpoint_every=N may change them.")
@click.option("--overwrite", is_flag=True,
              help="Start afresh where the checkpoint of -o's run is (its policy, checkpoint, replay and log are replaced).")
@click.option("--init", "init", metavar="POLICY", default=None,
              help="Start from this policy's Q-network and predictor (a file, or ease / hybrid / supervised: the shipped ones) "
                   "instead of from scratch, e.g. a hybrid fine-tuned from ease.  Its settings must match this run's.")
@click.option("--encoder", type=click.Choice(["lite0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped) or tiny (untrained, for tests).")
@click.option("--set", "overrides", multiple=True, metavar="FIELD=VALUE",
              help="Any DQNConfig field without an option of its own, e.g. --set lr=1e-4 (repeatable).")
@click.pass_context
@handle_errors
def track_train(ctx, sim_env, kind, output, steps, seed, resume, overwrite, init, encoder, overrides):
    """Train a DQN camera policy in the simulator (the paper's two stages: the predictor aligns, then TD learning).

    \b
    Examples:
      ease track train --sim Room-L4 --policy ease -o my_policy.pt --steps 40000
      ease track train -o my_policy.pt --resume                 after Ctrl-C: on with the run's own settings
      ease track train -o my_policy.pt --resume --steps 80000   a finished run, trained further
      ease track --sim City --policy my_policy.pt --episodes 10
    """

    from ..io.outputs import check_writable_file, plural
    from ..track.dqn import DQNConfig, checkpoint_path, saved_run, steps_said, train_dqn, write_learning_curve
    from .common import output_format

    check_writable_file(output, example="policy.pt")  # a folder is said to be one before its missing extension
    output_format(output, ("pt", "pth"))
    if init is not None:
        init = _init_name(init)
    distinct_files({"-o": output}, {"--init": policy_file(init) if init else None})
    settings = _parse_overrides(overrides)
    fresh = None
    if not resume:  # a bad setting is said before the run saved at -o is: it is the one to fix first
        fields = {"env": train_env_ids(sim_env), "reward": REWARD[kind], "seed": seed, "encoder": encoder, **settings}
        if steps is not None:
            fields["total_steps"] = steps
        if init is not None:
            fields["init"] = init
            from click.core import ParameterSource

            from ..track.dqn import INIT_SHAPE, load_init_file

            typed = ctx.get_parameter_source("encoder") != ParameterSource.DEFAULT  # one that differs is refused
            _, init_cfg, _ = load_init_file(init, encoder if typed else None)
            if init_cfg.encoder != encoder:
                LOG.info(f"encoder {init_cfg.encoder}: the one {init} was trained on")
            fields["encoder"] = encoder = init_cfg.encoder  # its encoder, and its network's settings but for those a --set names
            fields |= {k: getattr(init_cfg, k) for k in INIT_SHAPE if k not in settings}
        fresh = DQNConfig(**fields)
    check_run_output(output, checkpoint_path(output), resume, overwrite, "a file")
    if resume and not checkpoint_path(output).is_file():
        # not "training afresh" as `ease train` does: its inputs are on the command line, but a fresh run here would
        # take every setting --resume left to the checkpoint from the defaults, and train for many minutes
        raise InputError(f"nothing to resume: no training checkpoint {checkpoint_path(output)}; drop --resume to start a run")
    if resume and init is not None and _typed(ctx, "init"):
        raise InputError("--init starts a new run; --resume goes on from the checkpoint (which knows where it started from)")
    if resume:  # the saved run's settings, but for what was typed (a default, also a config file's, is no change)
        cfg, done = saved_run(output)
        cfg = _resumed(ctx, cfg, done, output, sim_env=sim_env, kind=kind, seed=seed, encoder=encoder, steps=steps,
                       settings=settings)
        if done >= cfg.total_steps:  # nothing to do: said in one line, and no file is touched
            said = f"{done:,} of {cfg.total_steps:,} steps" if done == cfg.total_steps else steps_said(done, cfg)
            say(f"{output}: the run is complete ({said}): nothing to resume; "
                f"--resume --steps N with N above {done:,} trains it further")
            return
        kind = KINDS[cfg.reward]
    else:
        cfg, done = fresh, 0
    no_td = cfg.total_steps < cfg.align_steps  # stage 1 is all there is: no TD update ever runs (they start at align_steps)
    LOG.info(f"{'resuming' if resume else 'training'} {kind} on {cfg.env}: {cfg.total_steps:,} steps, seed {cfg.seed}, "
             f"encoder {cfg.encoder}" + (f", from {cfg.init}" if cfg.init else "") + "; other settings: " +
             (", ".join(f"{k}={v}" for k, v in _non_defaults(cfg).items()) or "the defaults"))
    shown = interactive()
    with progress(f"training {kind}", cfg.total_steps, shown, completed=done) as advance:
        state = {"last": done, "row": None}

        def on_step(step, row):
            if no_td and not state.get("warned"):  # said once the run has started, so bad input stays one line
                state["warned"] = True
                LOG.warning(f"{'--steps' if steps is not None else 'total_steps'} {cfg.total_steps} is below align_steps "
                            f"({cfg.align_steps}): the Q-network will not learn (only the predictor adapts); give more "
                            "--steps or a lower --set align_steps=N")
            advance(step - state["last"], rate=_train_status(row))
            state["last"] = step
            # no bar: one line per log row (a resumed run's last saved row was said before it stopped)
            if not shown and not quiet() and "return" in row and row is not state["row"] and row["step"] > done:
                click.echo(f"step {row['step']:,.0f}: {_train_status(row)}", err=True)
            state["row"] = row

        try:
            result = train_dqn(cfg, output, resume=resume, on_step=on_step, log=lambda m: click.echo(m, err=True))
        finally:
            curve = write_learning_curve(output)
    ended = sum(int(r.get("ended", 0)) for r in result["log"])
    say(f"{output}: {steps_said(result['steps'], cfg)}, {plural(result['episodes'], 'episode')} started ({ended} finished), "
        f"{plural(result['updates'], 'TD update')} in " + (f"{result['seconds'] / 60:.1f} min" if result["seconds"] >= 60 else
                                                         f"{result['seconds']:.0f} s") + (f"; learning curve {curve}" if curve else ""))


def _init_name(spec: str) -> str:
    """--init as named in any case (``EASE``); a built-in policy that learns nothing is refused."""
    from ..track.policies import POLICIES, policy_name
    from ..track.policies.learned import SHIPPED

    name = policy_name(spec)
    if name in SHIPPED or Path(spec).is_file():
        return name
    if name in POLICIES:
        raise InputError(f"--init {spec}: {name} learns nothing to start from; give ease, hybrid, supervised or a policy file")
    return spec


def _non_defaults(cfg) -> dict:
    """The settings of ``cfg`` that differ from DQNConfig's defaults, but for those with an option of their own."""
    from dataclasses import MISSING, fields

    return {f.name: getattr(cfg, f.name) for f in fields(cfg)
            if f.name not in OWN_OPTIONS and f.default is not MISSING and getattr(cfg, f.name) != f.default}


REWARD = {"ease": "intrinsic", "hybrid": "hybrid", "supervised": "extrinsic"}  # --policy -> DQNConfig.reward
KINDS = {v: k for k, v in REWARD.items()}


def _typed(ctx, name: str) -> bool:
    """Whether the option was given (command line or environment), not a default (also not a config file's)."""
    from click.core import ParameterSource

    return ctx.get_parameter_source(name) in (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)


def train_env_ids(sim_env: str) -> str:
    """--sim of `ease track train`: one name or several, comma-separated -> the ids, comma-separated.  Read as
    `ease track eval --envs` reads its list, but a layout named twice stays: it takes two shares of the simulators."""
    return ",".join(env_id(name) for name in _listed(sim_env, "--sim", "environment"))


def _resumed(ctx, saved, done: int, output, *, sim_env, kind, seed, encoder, steps, settings):
    """The config a resume runs with: ``saved`` (the run's own) with what was typed for it.  --steps and
    --set log_every / checkpoint_every change it; any other option or --set typed with another value
    than the saved run's is refused in one line (a resumed run is that run)."""
    from dataclasses import replace

    from ..track.dqn import CHANGEABLE

    def typed(name):
        return _typed(ctx, name)

    keep = "a resume goes on with its settings: only --steps and --set log_every=N / checkpoint_every=N may change"
    own = (("sim_env", "--sim", sim_env, "trained on", train_env_ids(sim_env) if typed("sim_env") else None, "env"),
           ("kind", "--policy", kind, "trained as", REWARD[kind], "reward"),
           ("seed", "--seed", seed, "trained with seed", seed, "seed"),
           ("encoder", "--encoder", encoder, "trained with encoder", encoder, "encoder"))
    for param, option, given, said, value, field in own:
        if typed(param) and value != getattr(saved, field):
            was = getattr(saved, field)
            raise InputError(f"{option} {given}: {output} was {said} {KINDS[was] if field == 'reward' else was}; {keep}")
    settings = settings if typed("overrides") else {}  # a config file's --set is for new runs
    for name, value in settings.items():
        if name not in CHANGEABLE and value != getattr(saved, name):
            raise InputError(f"--set {name}={value}: {output} was trained with {name}={getattr(saved, name)!r}; {keep}")
    changes = {k: v for k, v in settings.items() if k in CHANGEABLE}
    if typed("steps"):
        if done - saved.num_envs >= steps:  # the uninterrupted run with --steps would have stopped before this step
            raise InputError(f"--steps {steps}: {output}'s run is at step {done:,} already; give more --steps "
                             "to train it further, or none to go on with its own")
        changes["total_steps"] = steps
    return replace(saved, **changes)


def _train_status(row) -> str:
    if "return" not in row:
        return f"eps {row.get('epsilon', 1):.2f}"
    if not row.get("ended"):  # no episode ended since the last row: no per-episode figures yet
        return f"{row['steps_per_s']:.0f} steps/s, eps {row['epsilon']:.2f}, no episode finished since the last row"
    return (f"{row['steps_per_s']:.0f} steps/s, eps {row['epsilon']:.2f}, per episode: r_int {row['intrinsic_return']:.1f}, "
            f"r_ext {row['extrinsic_return']:.1f}, AL {row['length']:.0f}")


# DQNConfig fields that `ease track train` sets through an option of their own: --set must not override them
OWN_OPTIONS = {"env": "--sim", "reward": "--policy ease | hybrid | supervised", "seed": "--seed", "total_steps": "--steps",
               "encoder": "--encoder", "init": "--init"}
TAKES = {int: "an integer", float: "a number", str: "a string", bool: "true or false (or yes / no, 1 / 0)"}


def _parse_overrides(items) -> dict:
    from dataclasses import fields

    from ..track.dqn import DQNConfig

    types = {f.name: f.type for f in fields(DQNConfig)}
    settable = [name for name in types if name not in OWN_OPTIONS]
    out, given = {}, {}
    for item in items:
        key, sep, value = item.partition("=")
        if sep and key in given:  # the last would win without a word
            raise InputError(f"--set {key} given twice ({given[key]!r}, {value!r}): give it once")
        given[key] = value
        if sep and key in OWN_OPTIONS:
            raise InputError(f"--set {item!r}: {key} has an option of its own: use {OWN_OPTIONS[key]}")
        if not sep or key not in types:
            raise InputError(f"--set {item!r}: use FIELD=VALUE with FIELD one of {', '.join(settable)}")
        kind = {"int": int, "float": float, "str": str, "bool": bool}.get(str(types[key]), str)
        try:
            if kind is bool:
                if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError(value)
                out[key] = value.lower() in ("true", "1", "yes")
            elif kind is int:  # 4000 or 4e3, never 1.5 cut to 1
                number = float(value)
                if not number.is_integer():
                    raise ValueError(value)
                out[key] = int(number)
            else:
                out[key] = kind(value)
        except (ValueError, OverflowError):  # OverflowError: int("inf")
            raise InputError(f"--set {item!r}: {key} takes {TAKES[kind]}") from None
    return out


@track.command("eval")
@click.option("--policy", "policies", required=True, help="Comma-separated policies: " + POLICY_HELP)
@click.option("--envs", default="Room,City,UrbanCity", show_default=True, help="Comma-separated environments (level L0 unless named).")
@click.option("--episodes", type=click.IntRange(1, None), default=100, show_default=True,
              help="Test episodes per policy and environment.")
@click.option("--seed", type=SEED, default=10_000, show_default=True, help="Seed of the first test episode.")
@click.option("--steps", type=click.IntRange(1, None), default=500, show_default=True,
              help="Step cap of an episode.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object per (policy, env) on stdout.")
@click.option("--csv", "csv_out", type=click.Path(), help="The table as CSV.")
@click.option("-o", "--output", type=click.Path(), help="The table as OUT.csv (as --csv) or OUT.json (a list of rows).")
@click.option("--episodes-out", type=click.Path(), help="Every episode as one JSON line.")
@click.option("--no-events", is_flag=True, help="Tracking only (Table II); skip the event scores (Table I).")
@click.option("--encoder", type=click.Choice(["lite0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped) or tiny (untrained, for tests).")
@click.option("--predictor", type=click.Path(dir_okay=False, exists=True),
              help="Initial event predictor of every episode [each policy's own, else the shipped one].")
@click.pass_context
@handle_errors
def track_eval(ctx, policies, envs, episodes, seed, steps, as_json, csv_out, output, episodes_out, no_events, encoder, predictor):
    """Tables I and II: AR, AL and success rate, and event IoU / MoF (Seg. Modes 1 and 2), per policy and environment.

    \b
    Example:
      ease track eval --policy ease,greedy,mil --envs Room,City,UrbanCity --episodes 100 --csv table.csv
    """
    from ..io.outputs import check_writable_file, plural
    from ..track.evaluate import run_episode, summarize
    from .common import output_format

    check_seeds(seed, episodes)
    outputs = {"--csv": (csv_out, "table.csv"), "-o": (output, "table.csv"), "--episodes-out": (episodes_out, "episodes.jsonl")}
    for option, (path, example) in outputs.items():  # a folder is said to be one before -o's missing extension
        if path:
            check_writable_file(path, example=example)
    if csv_out and Path(csv_out).suffix.lower() in (".json", ".jsonl"):  # CSV in a file named for JSON: a slip
        raise InputError(f"--csv {csv_out}: --csv writes CSV; for the table as JSON give -o {csv_out}")
    csv_paths, json_out = [p for p in (csv_out,) if p], None
    if output:
        if output_format(output, ("csv", "json")) == "csv":
            csv_paths.append(output)
        else:
            json_out = output
    env_ids = [eid for _, eid in _unique([(e, env_id(e)) for e in _listed(envs, "--envs", "environment")], "--envs",
                                         "environment", shown=str)]
    specs = [p for p, _ in _unique([(p, _policy_key(p)) for p in _listed(policies, "--policy", "policy")], "--policy", "policy")]
    for spec in specs:  # no output may write over a policy file, nor two outputs into one file
        distinct_files({option: path for option, (path, _) in outputs.items()}, {"--policy": policy_file(spec), "--predictor": predictor})
    if csv_out:  # nor land in a file named for something else (a trained policy.pt, say)
        output_format(csv_out, ("csv",), "--csv")
    if episodes_out:
        output_format(episodes_out, ("jsonl", "json"), "--episodes-out")
    encoder = adopted_encoder(ctx, specs, encoder)
    built = [build_policy(p, encoder) for p in specs]  # a bad name fails before any episode runs
    check_predictor(predictor, not no_events or any(pol.needs_perception for pol in built), encoder)
    perceiver = None
    rows = []
    open_cell = None
    lines = open(episodes_out, "w") if episodes_out else None
    try:
        with progress("evaluating", len(built) * len(env_ids) * episodes, interactive()) as advance:
            for pol in built:
                for eid in env_ids:
                    say_run(pol, eid, seed, episodes, steps, encoder, predictor, not no_events)
                    started = time.perf_counter()
                    eps = []
                    open_cell = (pol, eid, eps)  # what a Ctrl-C shows of the cell it stops
                    for k in range(episodes):
                        if perceiver is None and (pol.needs_perception or not no_events):
                            perceiver = build_perceiver(encoder, predictor)
                        ep = run_episode(eid, pol, perceiver if (pol.needs_perception or not no_events) else None, seed + k,
                                         max_steps=steps, events=not no_events,
                                         predictor=episode_predictor(pol, predictor))
                        eps.append(ep)
                        if lines:
                            lines.write(json.dumps(ep.record()) + "\n")
                            lines.flush()
                        advance(1)
                    took = time.perf_counter() - started
                    LOG.info(f"policy {pol.name} on {eid}: {plural(episodes, 'episode')}, {sum(ep.length for ep in eps)} steps in {took:.1f} s")
                    row = {"policy": pol.name, "env": eid, **summarize(eps)}
                    rows.append(row)
                    open_cell = None
                    if as_json:
                        click.echo(json.dumps(_rounded(row)))
    except KeyboardInterrupt:
        kept = [f"{p} ({plural(len(rows), 'finished row')})" for p in (*csv_paths, json_out) if p and rows]
        if episodes_out:
            kept.append(f"{episodes_out} (every finished episode)")
        shown = list(rows)  # the finished rows, and the open cell over the episodes it finished, marked
        if open_cell is not None and open_cell[2]:
            pol, eid, eps = open_cell
            shown.append({"policy": pol.name, "env": eid, **summarize(eps), "partial": True})
        if shown and not as_json and not quiet():
            _print_table(shown)
            kept.append("the table above (" + (f"{plural(len(rows), 'finished row')}" if rows else "")
                        + (", " if rows and len(shown) > len(rows) else "")
                        + ("the open row over its finished episodes" if len(shown) > len(rows) else "") + ")")
        why = "a table row is written when its policy and environment are done (--episodes-out FILE keeps each episode as it ends)"
        said = ("ease: interrupted; kept " + ", ".join(kept) + ("" if rows or episodes_out else f"; {why}") if kept
                else f"ease: interrupted; nothing kept: {why}")
        raise KeyboardInterrupt(said) from None
    finally:
        if lines:
            lines.close()
        for path in csv_paths if rows else ():
            _write_table(path, rows)
        if json_out and rows:
            with open(json_out, "w") as fh:
                json.dump([_rounded(r) for r in rows], fh, indent=1)
    if not as_json:
        _print_table(rows)


def _policy_key(spec: str):
    """What makes two --policy names one policy: a registered name in any case (``Greedy`` is ``greedy``), a file
    by the file itself (``tr/c.pt`` is ``./tr/c.pt``)."""
    import os

    from ..track.policies import policy_name

    file = policy_file(spec)
    return ("file", os.path.normcase(Path(file).resolve())) if file else ("name", policy_name(spec))


def _unique(items: list[tuple[str, object]], option: str, what: str, shown=None) -> list[tuple[str, object]]:
    """The first (name as typed, key) of each key, with a warning naming each repeat dropped (a repeat would run
    the same cells again); ``shown(key)``: what the key is called in the warning, beside the name kept."""
    first: dict = {}
    dropped = []
    for typed, key in items:
        if key in first:
            also = f", {shown(key)}" if shown is not None else ""
            dropped.append(f"{typed} (= {first[key]}{also})")
        else:
            first[key] = typed
    if dropped:
        LOG.warning(f"{option}: dropped the repeat{'s' if len(dropped) > 1 else ''} {', '.join(dropped)}; "
                    f"each {what} runs once")
    return [(typed, key) for key, typed in first.items()]


def _listed(value: str, option: str, what: str) -> list[str]:
    """The names of a comma-separated option; none at all (``,`` or an empty string) is refused: an empty table
    would say nothing."""
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        raise InputError(f"{option} {value!r}: name at least one {what}, e.g. {option} " +
                         ("Room,City" if option in ("--envs", "--sim") else "greedy,still"))
    return names


def _rounded(row: dict) -> dict:
    """A table row as --json, -o OUT.json and the CSV give it: numbers to 4 decimals."""
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}


def _write_table(path, rows):
    """The rows as CSV: every field a JSON row has, with the same values, in the columns of
    ``TABLE_COLUMNS`` and their order (the same header for every run; a cell the row has no value
    for is empty)."""
    import csv

    from ..track.evaluate import TABLE_COLUMNS

    columns = list(TABLE_COLUMNS) + [k for k in dict.fromkeys(k for r in rows for k in r) if k not in TABLE_COLUMNS]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow(_rounded(r))  # DictWriter leaves a missing field's cell empty


def _print_table(rows):
    from rich import box
    from rich.console import Console
    from rich.table import Table

    # fits 80 columns; the CSV / JSON have every column.  A policy is named as typed (a file by its path), whole:
    # a long one folds onto more lines of its cell rather than being cut (two policy.pt must stay apart)
    t = Table(title="closed-loop evaluation", caption="AR summed reward, AL episode length, SR reached the step cap; "
              "events: Mode 1 from L_E, Mode 2 from the controller's hidden state", box=box.SIMPLE_HEAD, pad_edge=False,
              padding=0)
    t.add_column("policy", justify="left", overflow="fold", min_width=min(12, max(len(r["policy"]) for r in rows)) if rows else 0)
    for c in ("env", "n", "AR", "AL", "SR", "IoU1", "MoF1", "IoU2", "MoF2"):
        t.add_column(c, justify="right", no_wrap=True)
    for r in rows:
        t.add_row(r["policy"], r["env"].split("/")[-1].removesuffix("-v0") + (" (so far)" if r.get("partial") else ""),
                  str(r["episodes"]), f"{r['reward_mean']:.0f} ± {r['reward_std']:.0f}",
                  f"{r['length_mean']:.0f} ± {r['length_std']:.0f}", f"{r['success_rate']:.0%}", _fmt(r.get("mode1_iou"), 2),
                  _fmt(r.get("mode1_mof"), 2), _fmt(r.get("mode2_iou"), 2), _fmt(r.get("mode2_mof"), 2))
    if not quiet():
        Console().print(t)


track.add_command(track_calibrate)
