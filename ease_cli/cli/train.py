"""`ease train`: the predictor trained with the free-energy loss (Eq. 1) on videos or feature files."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..logs import LOG
from .common import Finite, InputError, check_run_output, handle_errors, interactive, output_format, progress, say


@click.command()
@click.argument("inputs", nargs=-1, required=True)
@click.option("-o", "--output", required=True, type=click.Path(), help="predictor.pt")
@click.option("--epochs", type=click.IntRange(1, None), default=20, show_default=True,
              help="Passes over the training frames.")
@click.option("--seq-len", type=click.IntRange(2, None), default=16, show_default=True, help="Truncated BPTT length in frames.")
@click.option("--batch", type=click.IntRange(1, None), default=8, show_default=True,
              help="Sequences per optimiser step.")
@click.option("--lr", type=Finite(0, 1, min_open=True), default=1e-3, show_default=True,
              help="Adam learning rate.")
@click.option("--lam", type=Finite(0, None), default=1.0, show_default=True, help="lambda of Eq. 1.")
@click.option("--tau", type=Finite(0, None, min_open=True), default=0.1, show_default=True, help="tau of Eq. 2.")
@click.option("--hidden", type=click.IntRange(4, 1024), default=64, show_default=True,
              help="Channels of the predictor's ConvLSTM state.")
@click.option("--fps", type=Finite(0, None, min_open=True), default=None,
              help="Train on about this many frames per second of each video [all].")
@click.option("--encoder", type=click.Choice(["lite0", "b0", "tiny"]), default="lite0", show_default=True,
              help="Visual encoder: lite0 (EfficientNet-Lite0, ImageNet weights shipped), b0 (needs --weights) or tiny (untrained, for tests).")
@click.option("--weights", type=click.Path(dir_okay=False), default=None,
              help="Encoder weights file (needed for b0).")
@click.option("--resume", is_flag=True,
              help="Continue from the checkpoint of -o's run if it exists (same inputs, --seq-len, --lam, --tau and --hidden; "
                   "--epochs, --lr, --batch and --seed may change).")
@click.option("--overwrite", is_flag=True,
              help="Start afresh where OUTPUT is (its predictor, checkpoint and loss curve are replaced).")
@click.option("--seed", type=click.IntRange(0, None), default=0, show_default=True,
              help="Seed of the initial weights and of the windows each batch draws (the held-out part is always each input's end).")
@handle_errors
def train(inputs, output, **kw):
    """Train the predictor with the free-energy loss on videos or feature .npy files.

    The loss is Eq. 1 of the paper: global prediction error plus lambda times the
    uncertainty-weighted error.  The last 10% of each input is held out, and the run
    says whether the predictor beats the persistence predictor there.

    \b
    Examples:
      ease train clip1.mp4 clip2.mp4 -o predictor.pt --epochs 30
      ease train clip1.mp4 -o predictor.pt --epochs 60 --resume   after Ctrl-C (the same inputs)
      ease train clip3.mp4 -o predictor.pt --overwrite            a new run over the old one
      ease segment talk.mp4 --predictor predictor.pt
    """
    from ..io.features import without_thumbnails

    inputs = without_thumbnails(inputs)
    from ..core.train import TrainConfig, check_one_encoder, check_resume, encoded_path, input_fingerprints, state_path, train_predictor

    cfg = TrainConfig(epochs=kw["epochs"], seq_len=kw["seq_len"], batch=kw["batch"], lr=kw["lr"], lam=kw["lam"],
                      tau=kw["tau"], hidden=kw["hidden"], seed=kw["seed"])
    from ..io.outputs import check_writable_file, loss_curve_paths

    check_writable_file(output, example="predictor.pt")  # a folder is said to be one before its missing extension
    output_format(output, ("pt", "pth"))
    resume, overwrite = kw["resume"], kw["overwrite"]
    state = state_path(output)
    check_run_output(output, state, resume, overwrite, "a predictor")
    fingerprints = input_fingerprints(inputs, kw["encoder"], kw["weights"], kw["fps"])
    given = click.get_current_context().get_parameter_source("encoder") != click.core.ParameterSource.DEFAULT
    try:  # other inputs or settings are refused before any video is encoded
        check_one_encoder(fingerprints, kw["encoder"] if given else None)
        st = check_resume(output, cfg, fingerprints) if resume else None
    except ValueError as e:
        raise InputError(str(e)) from None
    from ..io.features import cached_features, is_feature_file, load_training_features
    from ..io.outputs import plural, write_loss_curve

    encoded = encoded_path(output)  # each video's features once encoded, until the run is complete

    def encodings_kept(then: str = "the same command goes on from there") -> str:
        n = sum(cached_features(encoded, fp).is_file() for fp, path in zip(fingerprints, inputs) if not is_feature_file(path))
        return (f"; the {plural(n, 'video')} encoded so far {'is' if n == 1 else 'are'} kept in {encoded}, and {then}"
                if n else "")

    result = None  # set once training has ended: an interrupt after that loses nothing
    done = len(st["losses"]) if st else 0
    try:
        try:
            feats = load_training_features(inputs, kw["encoder"], kw["weights"], kw["fps"],
                                           progress=lambda name, total: progress(name, total, interactive()),
                                           cache=encoded, fingerprints=fingerprints)
        except KeyboardInterrupt as e:
            e.said = "ease: interrupted while encoding the inputs, before training began" + (encodings_kept() or "; nothing was kept")
            raise
        LOG.info(f"{plural(len(feats), 'input')}, {sum(len(f) for f in feats):,} frames; epochs {cfg.epochs}, seq-len {cfg.seq_len}, "
                 f"batch {cfg.batch}, lr {cfg.lr:g}, lam {cfg.lam:g}, tau {cfg.tau:g}, hidden {cfg.hidden}, seed {cfg.seed}"
                 + (f"; resuming after epoch {done}" if done else ""))
        started = time.perf_counter()
        with progress("training", cfg.epochs, interactive(), completed=min(done, cfg.epochs)) as advance:
            try:
                result = train_predictor(feats, output, cfg, resume=resume, on_epoch=lambda e, loss, held, pers: advance(
                    1, rate=f"epoch {e}: loss {loss:.4g}, held out {held:.4g} (persistence {pers:.4g})"),
                    log=lambda m: click.echo(m, err=True), inputs=fingerprints,
                    stale=loss_curve_paths(output))
            except ValueError as e:  # settings the inputs cannot serve: what was encoded waits for other settings
                raise InputError(f"{e}{encodings_kept('a run of the same inputs with other settings reads it from there')}") from None
    except KeyboardInterrupt as e:
        if result is not None:  # training had ended (the bar was closing): finish as an uninterrupted run would
            _finish(result, output, cfg, encoded)
            raise KeyboardInterrupt("ease: interrupted after training had ended; everything above was written") from None
        if hasattr(e, "said"):  # the encoding stage's own words
            raise KeyboardInterrupt(e.said) from e
        res = getattr(e, "result", None)
        if res and len(res["losses"]) >= cfg.epochs:  # in the last epoch's report: every epoch is saved, finish the run
            _finish(res | {"trained": len(res["losses"]) - done}, output, cfg, encoded)
            raise KeyboardInterrupt("ease: interrupted after training had ended; everything above was written") from None
        msg = f"ease: {e.args[0]}" if e.args else "ease: interrupted before training began"
        if res and res["losses"]:  # the curves of the epochs that finished are kept too
            curve = write_loss_curve(res["losses"], output, res["heldout"], res["persistence_by_epoch"])
            msg += f"; loss curve in {curve}"
        if not res or not res["losses"]:
            msg += encodings_kept()
        raise KeyboardInterrupt(msg) from None
    LOG.info(f"{plural(result['trained'], 'epoch')} trained in {time.perf_counter() - started:.1f} s")
    _finish(result, output, cfg, encoded)


def _finish(result: dict, output, cfg, encoded) -> None:
    """What a run that trained to its last epoch writes and says (interrupts wait: it is written whole)."""
    import shutil

    from ..interrupts import interrupts_held
    from ..io.outputs import loss_curve_paths, plural, write_loss_curve

    with interrupts_held():
        shutil.rmtree(encoded, ignore_errors=True)  # the run is complete: a later --resume encodes again
        if not result["trained"]:  # a finished run resumed to no more epochs: nothing trained; only a missing curve is drawn
            if not Path(loss_curve_paths(output)[-1]).is_file() and result["losses"]:
                write_loss_curve(result["losses"], output, result["heldout"], result["persistence_by_epoch"])
            say(f"nothing to train: {output} already holds {len(result['losses'])} epochs (--epochs {cfg.epochs}); "
                "ask for more with a larger --epochs and --resume")
        else:
            curve = write_loss_curve(result["losses"], output, result["heldout"], result["persistence_by_epoch"])
            say(f"predictor saved to {output}; loss {result['losses'][0]:.4g} -> {result['losses'][-1]:.4g} "
                f"over {plural(len(result['losses']), 'epoch')}; curve in {curve}")
        say(_verdict(result["heldout"], result["persistence"], cfg.holdout))


def _verdict(heldout: list[float], persistence: float, share: float) -> str:
    """One plain sentence: does the trained predictor beat f_hat = f_t on frames it never saw?"""
    import math

    if not heldout or not math.isfinite(heldout[-1]) or not math.isfinite(persistence):
        return "no held-out frames (inputs too short): cannot say whether the predictor beats persistence"
    where = f"on the held-out last {share:.0%} of each input"
    if persistence <= 0:  # the held-out frames never change: persistence is exact
        return (f"{where}: the features do not change (persistence's loss is 0, the predictor's {heldout[-1]:.4g}): "
                "a still picture has no dynamics to learn")
    gain = 1 - heldout[-1] / persistence
    if abs(gain) < 0.001:
        return f"{where}: loss {heldout[-1]:.4g} against persistence's {persistence:.4g}: level with it (within 0.1%)"
    if gain > 0:
        return f"{where}: loss {heldout[-1]:.4g} against persistence's {persistence:.4g}: the predictor beats it by {gain:.1%}"
    return (f"{where}: loss {heldout[-1]:.4g} against persistence's {persistence:.4g}: the predictor does NOT beat "
            f"persistence ({-gain:.1%} worse)")
