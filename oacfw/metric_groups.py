"""The groups metrics are shown in: ``oacfw show``'s sections and the leaderboard's.

A metric key belongs to the first group whose pattern matches it (:data:`GROUPS`, in the
order they are shown); a key none matches (a plugin's own metric) is shown in a group named
after its metric plugin, after the built-in groups.  The compute-time keys
(``compute_p50_us``, ...) are not metrics but the run's timing, shown under ``compute``.
"""

from __future__ import annotations

import re

#: group -> pattern of the metric keys it holds, in display order
GROUPS: dict[str, re.Pattern[str]] = {
    # the headline score and its factors (the leaderboard's Summary shows score and success)
    "score": re.compile(r"^(score|success|score_(task|tracking|path|motion))$"),
    "safety": re.compile(r"^(min_clearance|collision_|max_penetration|self_collision_|"
                         r"max_self_penetration|plant_self_collision_|joint_limit_hits)"),
    "task": re.compile(r"^(ee_error_|path_length|time_stopped)"),
    "motion": re.compile(r"^(jerk_|cmd_)"),
    "kinematics": re.compile(r"^(ee_manip_|cp_manip_|manip_jump|projection_)"),
    "virtual constraints": re.compile(r"^(vc_|cp_switches$|cp_chatter$)"),
    "compute": re.compile(r"^(compute_|qp_fallbacks$)"),
}


def group_of(key: str, metric: str | None = None) -> str:
    """The group of metric ``key`` (``metric``: the plugin that declared it, the group of
    a key no pattern matches; ``"other"`` without one)."""
    for name, pattern in GROUPS.items():
        if pattern.search(key):
            return name
    return metric or "other"


def group_order(groups: set[str] | list[str]) -> list[str]:
    """``groups`` in display order: the built-in ones as :data:`GROUPS`, then the others
    alphabetically."""
    known = [g for g in GROUPS if g in groups]
    return known + sorted(set(groups) - set(GROUPS))
