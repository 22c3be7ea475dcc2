"""10 000 broken session files and option lists through ``selfcal solve``: every one ends in exit 0, 1 or 2,
never in an internal error (exit 3), a traceback or a NaN in a result (issue 14's acceptance; 300 cases in the
default run, 10 000 in the slow one)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from selfcal.cli import cli
from selfcal.io.session_file import write_session
from selfcal.sim.paper import paper_world
from selfcal.sim.scenes import rich_world

#: Values a mutation puts in place of a number, a word or a whole line.
NASTY = ["nan", "NaN", ".inf", "-.inf", "1e308", "1e400", "-1e400", "0", "-0", "1" + "0" * 60, "'12'", "true",
         "null", "[]", "{}", "[1, 2]", "{a: 1}", "''", "\"\\u0007\"", "~", "-", "&a", "*a", "!!binary aGk=",
         "\xb0", "\x00", "12:30", "0x1F", "1_000", "+5", ".5", "5.", "1e-400"]
OPTIONS = [("--method", ["sun2017", "linear", "refined", "nope"]),
           ("--pixel-noise", ["0.3", "nan", "-1", "0", "inf", "1e300", "x"]),
           ("--robot-noise", ["none", "auto", "0.5,0.05", "0,0", "nan,1", "1", "a,b"]),
           ("--distortion", ["none", "k1", "k1k2p1p2", "auto", "k9"]),
           ("--loss", ["linear", "huber", "cauchy", "soft"]),
           ("--loss-scale", ["1", "0", "-2", "nan"]),
           ("--skew", ["zero", "free", "maybe"]),
           ("--orientation-tol-deg", ["0.05", "-1", "nan", "1e9"]),
           ("--position-tol-mm", ["0.05", "-1", "inf"]),
           ("--prior-intrinsics", ["800,600,400,280", "800,600", "nan,1,2,3", "-1,1,1,1"]),
           ("--prior-mount", ["xyz_rotvec:0,0,0,0,0,0", "matrix:1,2", "nope:1", "/no/such/file.json"])]


def base_texts(tmp_path) -> list[str]:
    texts = []
    for world in (paper_world(), rich_world()):
        path = tmp_path / "base.yaml"
        write_session(world.to_session(rng=np.random.default_rng(0), image_noise_px=0.2), path)
        texts.append(path.read_text())
    return texts


def mutate(text: str, rng: np.random.Generator) -> bytes:
    lines = text.splitlines()
    for _ in range(int(rng.integers(1, 4))):
        kind = rng.choice(["token", "line", "byte", "delete", "duplicate", "swap", "indent"])
        i = int(rng.integers(len(lines)))
        if kind == "token":
            tokens = lines[i].replace(",", " , ").replace("[", " [ ").replace("]", " ] ").split(" ")
            candidates = [j for j, t in enumerate(tokens) if t.strip() not in ("", ",", "[", "]")]
            if candidates:
                tokens[int(rng.choice(candidates))] = str(rng.choice(NASTY))
            lines[i] = " ".join(tokens)
        elif kind == "line":
            lines[i] = lines[i].split(":")[0] + ": " + str(rng.choice(NASTY)) if ":" in lines[i] else str(rng.choice(NASTY))
        elif kind == "byte":
            raw = bytearray(lines[i].encode("utf-8", "surrogateescape"))
            if raw:
                raw[int(rng.integers(len(raw)))] = int(rng.integers(256))
            lines[i] = raw.decode("utf-8", "surrogateescape")
        elif kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = int(rng.integers(len(lines)))
            lines[i], lines[j] = lines[j], lines[i]
        else:
            lines[i] = " " * int(rng.integers(0, 7)) + lines[i].lstrip()
        if not lines:
            lines = [""]
    return "\n".join(lines).encode("utf-8", "surrogateescape")


def options(rng: np.random.Generator) -> list[str]:
    chosen = []
    if rng.random() < 0.3:
        for flag, values in OPTIONS:
            if rng.random() < 0.15:
                chosen += [flag, str(rng.choice(values))]
    if "--method" not in chosen:  # keep most cases fast: the linear methods, or refined at stated settings
        chosen = [*chosen, "--method", str(rng.choice(["linear", "sun2017", "linear", "refined"]))]
    if chosen[chosen.index("--method") + 1] == "refined" and rng.random() < 0.8:
        chosen = [c for c in chosen if c not in ("--robot-noise", "--distortion")]
        chosen += ["--robot-noise", "none", "--distortion", "none"]
    return chosen


def assert_no_internal_error(result, what):
    assert result.exit_code in (0, 1, 2), (what, result.exit_code, result.output[-500:], repr(result.exception))
    if result.exception is not None:
        assert isinstance(result.exception, SystemExit), (what, repr(result.exception))
    if result.exit_code in (0, 1) and "--json" in what:
        for line in result.stdout.splitlines():
            data = json.loads(line)
            values = [*data["intrinsics"].values(), *np.ravel(data["T_flange_camera"])]
            assert all(math.isfinite(v) for v in values), what


def run_cases(tmp_path, cases: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    texts = base_texts(tmp_path)
    runner = CliRunner()
    codes = {0: 0, 1: 0, 2: 0}
    for case in range(cases):
        path = tmp_path / f"case.{'json' if rng.random() < 0.1 else 'yaml'}"
        text = texts[int(rng.integers(len(texts)))]
        path.write_bytes(mutate(text, rng) if rng.random() < 0.7 else text.encode())
        args = ["solve", str(path), "--json", *options(rng)]
        result = runner.invoke(cli, args)
        assert_no_internal_error(result, f"case {case}: {' '.join(args)}\n{path.read_bytes()[:2000]!r}")
        codes[result.exit_code] += 1
    return codes


def test_300_broken_inputs_give_no_internal_error(tmp_path):
    codes = run_cases(tmp_path, 300, seed=1)
    assert codes[2] > 100 and codes[0] + codes[1] > 20  # both the refusals and the calibrations are exercised


@pytest.mark.slow
@pytest.mark.parametrize("quarter", range(4))  # four quarters, so that the test processes share them
def test_10000_broken_inputs_give_no_internal_error(tmp_path, quarter):
    codes = run_cases(tmp_path, 2_500, seed=2 + quarter)
    assert codes[2] > 750 and codes[0] + codes[1] > 250
