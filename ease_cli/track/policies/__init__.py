"""Camera policies: ``POLICIES = {name: factory}`` and ``make_policy(name, **kw)``.

No-learning policies live here: still, random, oracle (the truth; the upper bound),
greedy (a PID onto the uncertainty location u_t; the baseline EASE must beat) and the
OpenCV trackers (mil, camshift, kcf, csrt, mosse, tld).

Learned policies (the ease / hybrid / supervised DQNs) come from checkpoint files: a name
that is an existing file goes to :func:`load_policy_file`, which dispatches on the file's
suffix through ``FILE_LOADERS`` -- the place to register their loader
(``FILE_LOADERS[".pt"] = dqn.load_policy``) -- or add a named factory to ``POLICIES``.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

from ...errors import NOT_A_POLICY, PolicyError
from .base import Policy, State
from .greedy import GreedyPolicy
from .oracle import OraclePolicy
from .pid import PID, PIDConfig, to_action
from .random import RandomPolicy
from .still import StillPolicy
from .trackers import TRACKERS, TrackerPolicy

POLICIES: dict[str, Callable[..., Policy]] = {
    "still": StillPolicy,
    "random": RandomPolicy,
    "oracle": OraclePolicy,
    "greedy": GreedyPolicy,
    **{name: partial(TrackerPolicy, name) for name in TRACKERS},
}



def _learned(spec: str, **kw) -> Policy:
    from .learned import load_learned  # lazy: it pulls in the DQN module

    return load_learned(spec, **kw)


# the shipped DQN policies (ease_cli/data/policy_*.pt)
POLICIES.update({name: partial(_learned, name) for name in ("ease", "hybrid", "supervised")})

# suffix -> loader(path, **kw) -> Policy, for learned policies saved as files
FILE_LOADERS: dict[str, Callable[..., Policy]] = {".pt": _learned, ".pth": _learned}  # both as `ease track train -o` writes


def load_policy_file(path: str | Path, **kw) -> Policy:
    """A learned policy from its checkpoint file, by the file's suffix.  The loader gets ``path`` as given, so
    the policy is named by the path as typed (``runs/a/policy.pt`` and ``runs/b/policy.pt`` stay two names)."""
    return FILE_LOADERS[policy_suffix(path)](path, **kw)


def policy_suffix(path: str | Path) -> str:
    """``path``'s suffix, where a policy loader knows it; else the one line that refuses a file that is no policy."""
    suffix = Path(path).suffix.lower()
    if suffix not in FILE_LOADERS:
        known = ", ".join(FILE_LOADERS) or "none yet"
        raise PolicyError(f"{path}: {NOT_A_POLICY} (no loader for {suffix or 'suffix-less'} policy files; known: {known})")
    return suffix


def policy_name(spec: str) -> str:
    """The registered name ``spec`` spells in any case (``Greedy``, ``EASE``), else ``spec`` as it is: a name
    as typed first, then an existing file of that name, then the name in lower case (file paths keep their case).
    ``make_policy`` applies it, and the policy it makes carries the result as its ``name``: the one name of a
    policy in every table, JSON object and episode line."""
    if spec in POLICIES or Path(spec).is_file():
        return spec
    return spec.lower() if spec.lower() in POLICIES else spec


def make_policy(name: str, **kw) -> Policy:
    """The policy called ``name`` (see ``POLICIES``; any case), or the learned one saved in the file ``name``."""
    if not name.strip():
        raise PolicyError(f"no policy given: choose {', '.join(POLICIES)}, or a policy file")
    name = policy_name(name)
    if name in POLICIES:
        return POLICIES[name](**kw)
    path = Path(name)
    if path.is_file():
        return load_policy_file(name, **kw)
    if path.suffix.lower() in (*FILE_LOADERS, ".pth") or len(path.parts) > 1 or path.is_dir():  # meant as a file
        raise PolicyError(f"{name}: no such policy file" + (" (it is a folder)" if path.is_dir() else ""))
    raise PolicyError(f"unknown policy {name!r}: choose {', '.join(POLICIES)}, or a policy file")


__all__ = ["FILE_LOADERS", "NOT_A_POLICY", "PID", "POLICIES", "PIDConfig", "Policy", "State", "TRACKERS", "GreedyPolicy",
           "OraclePolicy", "RandomPolicy", "StillPolicy", "TrackerPolicy", "load_policy_file", "make_policy", "policy_name",
           "to_action"]
