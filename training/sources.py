"""The motion capture we train and evaluate on: catalogue, licences, splits.

Sources live outside the repository (default ../shared/mocap; set
HYBRIDCAP_MOCAP to move it). Clips are retargeted onto the template at 60 fps
and cached under datasets/motions/. Only CMU data may train shipped weights;
Bandai Namco (CC BY-NC 4.0) is for evaluation and experiments only.

CMU comes in four conversions: the original ASF/AMC, BVH on Reallusion's CC_Base
rig, the Daz-named BVH collection and keijiro/CMUMocap's FBX. A trial (subject,
trial number) is listed once: where two conversions hold it, the one listed first
in CMU_KINDS is kept (duplicate_trials() says which were left out).

    python -m training.sources --card docs/data_card.md    # write the data card
    python -m training.sources --card docs/data_card.md --checks   # with the retarget's checks per row
"""
from __future__ import annotations

import argparse
import csv
import os
import re
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from core.atomic import atomic_write_text
from core.joint_limits import outside_limits_deg
from core.motion import Motion, load_motion
from core.motion_io.asf_amc import read_asf_amc
from core.motion_io.bvh import read_bvh_motion
from core.motion_io.source import SourceMotion
from core.retarget import (BANDAI_NAMCO, CC_BASE, CMU_ASF, CMU_ASF_BVH, DAZ, KEIJIRO_NEO, JointMap, mapped_positions,
                           retarget, torso_pitch_deg)
from core.template import load_template

REPO = Path(__file__).resolve().parents[1]
MOCAP = Path(os.environ.get("HYBRIDCAP_MOCAP", REPO.parent / "shared" / "mocap"))
CACHE = REPO / "datasets" / "motions"

LICENCES = {
    "cmu": "CMU Graphics Lab Motion Capture Database terms: free for research and for use in products; "
           "do not resell the data itself. Acknowledge mocap.cs.cmu.edu (NSF EIA-0196217).",
    "bandai_namco": "CC BY-NC 4.0 (non-commercial): evaluation and experiments only, never in shipped weights.",
}
# Held-out clips by name (the rest of CMU trains). Validation and test are dance-heavy:
# modern dance, salsa (both partners), and the dance-style Bandai takes for evaluation.
VALIDATION = ("05_10", "05_11", "60_13", "61_13", "90_30")
TEST = ("05_16", "05_17", "60_14", "61_14", "55_25")
# CMU conversions in order of preference for a trial more than one holds.
CMU_KINDS = ("asf_amc", "bvh_cc_base", "bvh_daz", "fbx_keijiro")
# What the CMU index's terse descriptions leave out (../shared/mocap/README.md).
SUBJECT_TOPICS = {85: "breakdance", 135: "martial arts"}
# Daz-named BVH: frame 0 is the T-pose and frames 1-5 blend from it into the motion.
DAZ_LEAD_IN = 6
# Clips left out, and why.
EXCLUDED = {
    ("bvh_daz", "09_10"): "a broken conversion of a run: its first 5 frames lie 1.2 m below the rest (then "
                          "the root jumps 2.4 m), the root moves at 9-11 m/s in bursts, and retargeted, the "
                          "lowest foot point stays 32 cm above the floor at the median frame",
}


@dataclass(frozen=True)
class Clip:
    name: str
    source: str          # 'cmu' or 'bandai_namco'
    kind: str            # 'asf_amc', 'bvh_cc_base' or 'bvh_bandai'
    path: Path
    fps: float
    description: str
    asf: Path | None = None

    @property
    def trial(self) -> tuple[int, int] | None:
        """(subject, trial) of a CMU clip, whatever the file's spelling (002_01 and 02_01 alike)."""
        m = re.fullmatch(r"(\d+)_(\d+)", self.name)
        return (int(m.group(1)), int(m.group(2))) if self.source == "cmu" and m else None

    @property
    def trial_id(self) -> str:
        """The CMU spelling, as VALIDATION and TEST list trials ('05_10'); other clips' own name."""
        return f"{self.trial[0]:02d}_{self.trial[1]:02d}" if self.trial else self.name

    @property
    def split(self) -> str:
        if self.source == "bandai_namco":
            return "eval_nc"
        return "val" if self.trial_id in VALIDATION else "test" if self.trial_id in TEST else "train"

    @property
    def is_dance(self) -> bool:
        return "dance" in self.description.lower() or "salsa" in self.description.lower()


def _cmu_index() -> dict[tuple[int, int], tuple[str, float]]:
    out = {}
    path = MOCAP / "cmu" / "cmu_index.csv"
    if path.exists():
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                try:
                    out[(int(row["Subject"]), int(row["Trial #"]))] = (row["Motion Description"], float(row["framerate"]))
                except (KeyError, ValueError):
                    continue
    return out


def _bvh_header(path: Path) -> tuple[int, float]:
    """(frames, fps) from a BVH file's MOTION header, without reading the motion."""
    frames, fps = 0, 0.0
    with open(path, errors="replace") as f:
        for line in f:
            if line.startswith("Frames:"):
                frames = int(line.split()[1])
            elif line.startswith("Frame Time:"):
                fps = 1.0 / float(line.split()[2])
                break
    return frames, fps


def _all_clips() -> list[Clip]:
    """Every clip of every source, trials held by two CMU conversions included."""
    index = _cmu_index()
    clips = []
    for amc in sorted((MOCAP / "cmu" / "asf_amc").glob("*.amc")):
        subject, trial = (int(x) for x in amc.stem.split("_"))
        desc, fps = index.get((subject, trial), ("", 120.0))
        fps = 60.0 if subject in (60, 61) else fps
        clips.append(Clip(amc.stem, "cmu", "asf_amc", amc, fps, desc, amc.with_name(f"{subject:02d}.asf")))
    for bvh in sorted((MOCAP / "cmu" / "bvh_cc_base").glob("*/*.bvh")):
        subject, trial = (int(x) for x in bvh.stem.split("_"))
        desc, _ = index.get((subject, trial), ("", 60.0))
        clips.append(Clip(bvh.stem, "cmu", "bvh_cc_base", bvh, 60.0, desc))
    for bvh in sorted((MOCAP / "cmu" / "bvh_daz").glob("*.bvh")):
        if ("bvh_daz", bvh.stem) in EXCLUDED:
            continue
        subject, trial = (int(x) for x in bvh.stem.split("_"))
        desc, _ = index.get((subject, trial), ("", 120.0))
        # 120 fps, except 16_01 and 16_02 (30 fps, the ASF-named skeleton): the header says.
        clips.append(Clip(bvh.stem, "cmu", "bvh_daz", bvh, _bvh_header(bvh)[1] or 120.0, desc))
    for fbx in sorted((MOCAP / "cmu" / "fbx_keijiro").glob("*.fbx")):
        if fbx.stem == "Base":                 # the rig alone, in its T-pose: the clips' rest pose
            continue
        subject, trial = (int(x) for x in fbx.stem.split("_"))
        desc, _ = index.get((subject, trial), ("", 120.0))
        topic = SUBJECT_TOPICS.get(subject)
        # keijiro's conversion runs at 30 fps (the rate Blender's importer reads from each file).
        clips.append(Clip(fbx.stem, "cmu", "fbx_keijiro", fbx, 30.0, f"{topic} - {desc}" if topic else desc))
    for bvh in sorted((MOCAP / "bandai_namco" / "data").glob("*.bvh")):
        content, style = bvh.stem.split("_")[1:3]
        clips.append(Clip(bvh.stem, "bandai_namco", "bvh_bandai", bvh, 30.0, f"{content} ({style})"))
    return clips


def _dedup(clips: list[Clip]) -> tuple[list[Clip], list[tuple[Clip, Clip]]]:
    """Clips with each CMU trial once (the conversion first in CMU_KINDS kept), and (left out, kept) pairs."""
    keep: dict[tuple[int, int], Clip] = {}
    for c in sorted((c for c in clips if c.trial), key=lambda c: CMU_KINDS.index(c.kind)):
        keep.setdefault(c.trial, c)
    out, dropped = [], []
    for c in clips:
        if c.trial and keep[c.trial] is not c:
            dropped.append((c, keep[c.trial]))
        else:
            out.append(c)
    return out, dropped


def catalogue() -> list[Clip]:
    """Every clip we use, each CMU trial once (see duplicate_trials)."""
    return _dedup(_all_clips())[0]


def duplicate_trials() -> list[tuple[Clip, Clip]]:
    """(clip left out, clip kept) for each CMU trial that two conversions hold. The Daz BVH
    collection repeats 02_01-02_04, 03_01, 03_02, 06_01 and 07_01-07_12 of bvh_cc_base and
    05_01 of asf_amc; the earlier conversions are kept (the CC_Base clips were thought to begin
    with a T-pose, 12 of the 41 do; asf_amc is the original)."""
    return _dedup(_all_clips())[1]


def _lead_in(src: SourceMotion, daz: bool) -> int:
    """Frames to drop at the start of a Daz-named BVH clip: the T-pose and the blend out of it
    (DAZ_LEAD_IN), and up to the last jump of the root (by 8 % of the leg's length in a frame)
    in the first half second: 07_12 begins with two frames far below the floor, and 03_02's
    first 25 frames are frozen, then jump."""
    P = src.positions[:, 0]
    hips = [n for n in ("lThigh", "lfemur") if n in src.names]
    feet = [n for n in ("lFoot", "lfoot") if n in src.names]
    leg = np.linalg.norm(src.rest_positions[src.index(hips[0])] - src.rest_positions[src.index(feet[0])]) \
        if hips and feet else 1.0
    steps = np.linalg.norm(np.diff(P[: int(0.5 * src.fps) + 1], axis=0), axis=1)
    jumps = np.flatnonzero(steps > 0.08 * leg)
    return max(DAZ_LEAD_IN if daz else 0, int(jumps[-1]) + 1 if len(jumps) else 0)


def _sliced(src: SourceMotion, start: int) -> SourceMotion:
    return replace(src, positions=src.positions[start:], rotations=src.rotations[start:],
                   meta={**src.meta, "dropped_frames": start})


def read_daz_bvh(path) -> tuple[SourceMotion, object]:
    """A clip of the Daz-named BVH collection without its lead-in, and its joint map
    (DAZ, or CMU_ASF_BVH for the clips on the ASF-named skeleton)."""
    src = read_bvh_motion(path)
    daz = "abdomen" in src.names
    return _sliced(src, _lead_in(src, daz)), DAZ if daz else CMU_ASF_BVH


# Standing first frames, arms and legs hanging: the retarget's reference (core.retarget.retarget)
# for sources whose zero pose is no pose. A clip's own first frame may be a guard, a bent arm or
# a T-pose, and the smallest turns from it set each limb's twist: from their own first frames the
# CC_Base clips had 11.7 % of joint-frames more than 20 degrees outside core.joint_limits (a third
# of the training clips), 0.27 % from this one; Bandai Namco's kicks and punches had their elbows
# 108-139 degrees outside on every frame, none from BANDAI_STANDING.
CC_BASE_STANDING = MOCAP / "cmu" / "bvh_cc_base" / "002" / "002_01.bvh"
BANDAI_STANDING = MOCAP / "bandai_namco" / "data" / "dataset-1_walk_normal_001.bvh"


@lru_cache(maxsize=None)
def standing_frame(path: Path) -> SourceMotion:
    """The first frame of a standing clip (CC_BASE_STANDING, BANDAI_STANDING), read once for all
    the clips retargeted from it."""
    src = read_bvh_motion(path)
    return replace(src, positions=src.positions[:1], rotations=src.rotations[:1])


def bandai_reference(src: SourceMotion) -> SourceMotion | None:
    """BANDAI_STANDING's first frame where the clip has that skeleton (the same joints and offsets),
    else None: the clip's own first frame (core.retarget.retarget's reference)."""
    standing = standing_frame(BANDAI_STANDING) if BANDAI_STANDING.exists() else None
    same = standing is not None and standing.names == src.names and \
        np.allclose(standing.rest_positions, src.rest_positions, atol=1e-4)
    return standing if same else None


def retarget_bandai(path: Path, rest: np.ndarray) -> Motion:
    """A Bandai Namco clip on the template, its limbs' twists from bandai_reference."""
    src = read_bvh_motion(path)
    return retarget(src, BANDAI_NAMCO, rest, reference=bandai_reference(src))


@dataclass(frozen=True)
class SourceClip:
    """What load_clip retargets: the source as read, its joint map, the standing reference (None:
    the map's own) and the frames dropped from the front after the retarget."""
    motion: SourceMotion
    joint_map: JointMap
    reference: SourceMotion | None = None
    drop: int = 0


def read_source(clip: Clip) -> SourceClip:
    if clip.kind == "asf_amc":
        return SourceClip(read_asf_amc(clip.asf, clip.path, clip.fps), CMU_ASF)
    if clip.kind == "bvh_cc_base":
        # The reference is CC_BASE_STANDING's first frame. Frame 0 is a prepended T-pose in some
        # files (12 of the 41), not in others: dropped either way.
        return SourceClip(read_bvh_motion(clip.path), CC_BASE, standing_frame(CC_BASE_STANDING), drop=1)
    if clip.kind == "bvh_daz":
        return SourceClip(*read_daz_bvh(clip.path))
    if clip.kind == "fbx_keijiro":
        # Blender's FBX importer, in a child process.
        from .fbx_motion import read_fbx_motion
        return SourceClip(read_fbx_motion(clip.path, clip.path.with_name("Base.fbx")), KEIJIRO_NEO)
    src = read_bvh_motion(clip.path)
    return SourceClip(src, BANDAI_NAMCO, bandai_reference(src))


def retarget_source(source: SourceClip, rest: np.ndarray) -> Motion:
    m = retarget(source.motion, source.joint_map, rest, reference=source.reference)
    return m.slice(source.drop, len(m)) if source.drop else m


def load_clip(clip: Clip, use_cache: bool = True) -> Motion:
    """The clip retargeted onto the template at 60 fps (cached)."""
    # ("_torso": the torso's lean matched to the source's, core.retarget, since 2026-12-22)
    cache = CACHE / f"{clip.source}_{clip.name}_torso.npz"
    if use_cache and cache.exists():
        return load_motion(cache)
    m = retarget_source(read_source(clip), load_template().rest_joints)
    # Put the floor at y = 0: the lowest foot point over the clip.
    feet = m.joints[:, [10, 11, 7, 8], 1]
    m.trans[:, 1] -= feet.min() - 0.05
    if use_cache:
        CACHE.mkdir(parents=True, exist_ok=True)
        m.save(cache)
    return m


WINDOW_S = 6.0        # GenerationConfig's default window (seq_len 360 at 60 fps)
KIND_NOTES = {
    "asf_amc": "CMU's original ASF skeletons and AMC motions",
    "bvh_cc_base": "CMU retargeted to Reallusion's CC_Base rig (BVH, 60 fps; a T-pose frame first in some files, "
                   "dropped); retargeted from 002_01's standing first frame (CC_BASE_STANDING)",
    "bvh_daz": "the widely shared Daz-named BVH conversion of CMU (120 fps; 16_01 and 16_02 on the ASF-named "
               "skeleton at 30 fps); the T-pose frame and the blend out of it are dropped",
    "fbx_keijiro": "keijiro/CMUMocap's FBX clips (30 fps, its Neo rig; read with Blender's FBX importer, "
                   "training/fbx_motion.py)",
    "bvh_bandai": "Bandai Namco Research Motion Dataset 1 (BVH, 30 fps); retargeted from the standing first frame "
                  "of walk_normal_001 where a clip has its skeleton (BANDAI_STANDING), else from its own first frame",
}


OUTSIDE_DEG = 20.0    # a joint this far outside core.joint_limits is a retarget fault, not a dancer


@dataclass(frozen=True)
class RetargetCheck:
    """How far one row's retargets are from what a performer does (training.sources --checks)."""
    outside_pct: float        # % of joint-frames more than OUTSIDE_DEG outside core.joint_limits
    torso_change_deg: float   # the torso's lean (core.retarget.torso_pitch_deg) retargeted minus the source's, mean over clips


def retarget_checks(clips: list[Clip]) -> dict[tuple[str, str, str], RetargetCheck]:
    """Per (source, format, split). A limb twisted by the retarget's reference reads in
    outside_pct; a torso the retarget leans (the template's spine segments divide the source's
    bend differently) in torso_change_deg. Reads every source once and retargets it (as load_clip
    does, without its cache or its floor: neither check sees the root's height)."""
    rest = load_template().rest_joints
    sums: dict[tuple[str, str, str], list[float]] = {}
    for c in clips:
        source = read_source(c)
        m = retarget_source(source, rest)
        far = outside_limits_deg(m.local_rots) > OUTSIDE_DEG
        mapped = mapped_positions(source.motion, source.joint_map)[source.drop:]
        change = float(torso_pitch_deg(m.joints).mean() - torso_pitch_deg(mapped).mean())
        n = sums.setdefault((c.source, c.kind, c.split), [0, 0, 0.0, 0])
        n[0] += int(far.sum())
        n[1] += far.size
        n[2] += change
        n[3] += 1
    return {key: RetargetCheck(100.0 * bad / total, change / clips_n)
            for key, (bad, total, change, clips_n) in sums.items()}


def data_card(clips: list[Clip], duplicates: list[tuple[Clip, Clip]] = (),
              checks: dict[tuple[str, str, str], RetargetCheck] | None = None) -> str:
    """checks: retarget_checks' figures, two columns when given."""
    rows = {}
    for c in clips:
        key = (c.source, c.kind, c.split)
        n, minutes, long, dance = rows.get(key, (0, 0.0, 0.0, 0))
        seconds = clip_seconds(c)
        rows[key] = (n + 1, minutes + seconds / 60.0, long + (seconds >= WINDOW_S) * seconds / 60.0, dance + c.is_dance)
    out = ["# Data card", "",
           "Motion capture behind HybridCap's synthetic training and evaluation data",
           f"(written by `python -m training.sources --card docs/data_card.md{' --checks' if checks else ''}`).", "",
           f"| source | format | split | clips | minutes | in clips of {WINDOW_S:.0f} s or more | dance clips |"
           + (f" joint-frames over {OUTSIDE_DEG:.0f} degrees outside the joint limits (%) | torso lean, retargeted "
              "minus source (degrees, + forward) |" if checks else ""),
           "| --- | --- | --- | ---: | ---: | ---: | ---: |" + (" ---: | ---: |" if checks else "")]
    for key, (n, minutes, long, dance) in sorted(rows.items()):
        source, kind, split = key
        out.append(f"| {source} | {kind} | {split} | {n} | {minutes:.1f} | {long:.1f} | {dance} |"
                   + (f" {checks[key].outside_pct:.2f} | {checks[key].torso_change_deg:+.1f} |" if checks else ""))
    if checks:
        out += ["", (f"The last two columns check the retarget (training.sources.retarget_checks). First, the share of "
                     f"each row's joint-frames more than {OUTSIDE_DEG:.0f} degrees from the nearest rotation inside "
                     "core.joint_limits (core.joint_limits.outside_limits_deg): a reference frame that twists a limb "
                     "reads here (the CC_Base clips read 11.7 %, a mean over clips, when each was retargeted from its "
                     "own first frame, before 2026-12-22). Then how much the retarget changes the torso's lean "
                     "(core.retarget.torso_pitch_deg, the pelvis-to-head line against vertical, towards the front), "
                     "the retargeted clip's mean minus its source's at the same joints (core.retarget.mapped_positions), "
                     "averaged over the row's clips. Each bone keeps its source's direction, but a source that divides "
                     "its spine differently from the template would change the whole torso's lean (bone by bone: ASF "
                     "-4.8 degrees, Daz -7.0, keijiro -8.4, Bandai Namco -6.9, CC_Base +1.2, before 2026-12-22), so "
                     "the retarget turns spine1-spine3 together until the pelvis-to-neck line points as the source's "
                     "(core.retarget._match_torso).")]
    out += ["", (f"`python -m training.generate` cuts windows of `seq_len` frames (by default 360, {WINDOW_S:.0f} s; "
                 "`training/configs/wide_motion.json`: 120): a clip shorter than one window (after the time "
                 "scaling) gives none.")]
    out += ["", "Formats:", ""] + [f"- {k}: {v}." for k, v in KIND_NOTES.items() if any(c.kind == k for c in clips)]
    out += ["", "## Licences", ""] + [f"- **{k}**: {v}" for k, v in LICENCES.items()]
    out += ["", "## Splits", "",
            f"- validation (dance-heavy, CMU): {', '.join(VALIDATION)}",
            f"- test (dance-heavy, CMU): {', '.join(TEST)}",
            "- eval_nc: every Bandai Namco clip; never used for training shipped weights.",
            "- train: every other CMU clip."]
    if duplicates:
        by_kind: dict[tuple[str, str], list[str]] = {}
        for dup, kept in duplicates:
            by_kind.setdefault((dup.kind, kept.kind), []).append(dup.trial_id)
        out += ["- each CMU trial once: " + "; ".join(
            f"{len(names)} {dup} clip{'s' if len(names) > 1 else ''} left out as {kept} holds "
            f"{'them' if len(names) > 1 else 'it'} ({', '.join(names)})"
            for (dup, kept), names in sorted(by_kind.items())) + "."]
    out += [f"- left out: {kind} {name}, {why}." for (kind, name), why in EXCLUDED.items()]
    out += ["", "Synthetic observations (cameras, 2D keypoints, IMUs) are generated from these clips by",
            "`python -m training.generate`; see `training/` for the models of each."]
    return "\n".join(out) + "\n"


def clip_seconds(c: Clip) -> float:
    """The clip's length in seconds, from its file's header (FBX: the retargeted clip, cached)."""
    if c.kind == "fbx_keijiro":
        return len(load_clip(c)) / 60.0
    if c.kind == "asf_amc":
        return sum(1 for line in open(c.path) if line.strip().isdigit()) / c.fps
    frames, fps = _bvh_header(c.path)
    return frames / (fps or c.fps)


def _kept_sections(card: Path) -> str:
    """What other tools wrote into an existing card: everything from its first '<!-- ' line on
    (training/varied_set.py's section)."""
    if not card.exists():
        return ""
    text = card.read_text()
    at = text.find("\n<!-- ")
    return text[at + 1:] if at >= 0 else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="catalogue of motion sources")
    ap.add_argument("--card", type=Path, help="write the data card here (sections other tools wrote are kept)")
    ap.add_argument("--checks", action="store_true",
                    help="add the retarget's checks per row: joint-frames outside core.joint_limits and the torso's "
                         "lean against the source's (reads and retargets every source)")
    args = ap.parse_args(argv)
    all_clips = _all_clips()
    clips, duplicates = _dedup(all_clips)
    text = data_card(clips, duplicates, retarget_checks(clips) if args.checks else None)
    if args.card:
        kept = _kept_sections(args.card)
        text = text + ("\n" + kept if kept else "")
        atomic_write_text(args.card, text)
        print(f"wrote {args.card}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
