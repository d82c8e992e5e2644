"""Truncated and bit-flipped bags into `imcic analyze` and `imcic replay`: a clear
error (exit code 2 and the reason), or a result that says it was recovered, or exactly the
intact bag's result; never a traceback, never a different figure without a word."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import test_bag
from fuzzing import BAGS, PROCESS
from hypothesis import given
from hypothesis import strategies as st

from imcic_ros.cli import main

SAMPLES = 800  # 0.8 s of the synthetic run of test_bag: contact from 0.5 s; ~0.15 s to analyse


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    n, test_bag.N = test_bag.N, SAMPLES
    try:
        yield test_bag._write_bag(tmp_path_factory.mktemp("intact") / "run")
    finally:
        test_bag.N = n


def _damage(bag: Path, data: st.DataObject, where: Path) -> Path:
    """A copy of `bag` in `where`, damaged as a killed writer, a full disk, a bad disk or a bad
    copy would leave it: the MCAP cut (with or without its metadata.yaml), bits flipped or bytes
    overwritten in it, or its metadata.yaml damaged."""
    out = where / "bag"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(bag, out)
    (mcap,) = out.glob("*.mcap")
    raw = bytearray(mcap.read_bytes())
    kind = data.draw(st.sampled_from(["cut", "cut_keep_metadata", "flip", "overwrite", "metadata"]), label="kind")
    if kind.startswith("cut"):
        mcap.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1), label="cut at")])
        if kind == "cut":
            (out / "metadata.yaml").unlink()
    elif kind == "flip":
        for bit in data.draw(st.lists(st.integers(0, 8 * len(raw) - 1), min_size=1, max_size=8), label="bits"):
            raw[bit // 8] ^= 1 << (bit % 8)
        mcap.write_bytes(raw)
    elif kind == "overwrite":
        at = data.draw(st.integers(0, len(raw) - 1), label="at")
        junk = data.draw(st.binary(min_size=1, max_size=64), label="junk")
        raw[at : at + len(junk)] = junk
        mcap.write_bytes(raw[: len(raw)])
    else:
        meta = bytearray((out / "metadata.yaml").read_bytes())
        for bit in data.draw(st.lists(st.integers(0, 8 * len(meta) - 1), min_size=1, max_size=4), label="bits"):
            meta[bit // 8] ^= 1 << (bit % 8)
        (out / "metadata.yaml").write_bytes(meta)
    return out


@pytest.fixture(scope="module")
def intact_report(intact: Path) -> list[dict[str, Any]]:
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["analyze", str(intact), "--json"]) == 0
    runs: list[dict[str, Any]] = json.loads(out.getvalue())["runs"]
    return runs


def _without_path(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("bag", "name", "notes")} for r in runs]


@BAGS
@given(st.data())
def test_a_damaged_bag_is_analysed_as_recovered_or_refused_never_silently_wrong(
    intact: Path, intact_report: list[dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    data: st.DataObject,
) -> None:
    bag = _damage(intact, data, tmp_path)
    capsys.readouterr()
    rc = main(["analyze", str(bag), "--json"])  # an exception here is a traceback for the user
    out, err = capsys.readouterr()
    if rc != 0:
        assert rc == 2 and err.startswith("imcic analyze: ") and "Traceback" not in err, err
        return
    runs = json.loads(out)["runs"]
    flagged = any(r["notes"] for r in runs) or "imcic analyze: " in err
    assert flagged or _without_path(runs) == _without_path(intact_report), (
        "a damaged bag gave other figures without a word"
    )


@pytest.mark.ros
@PROCESS
@given(st.data())
def test_a_damaged_bag_is_replayed_as_recovered_or_refused_never_silently_short(
    intact: Path, ros_env: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str], data: st.DataObject
) -> None:
    bag = _damage(intact, data, tmp_path)
    capsys.readouterr()
    rc = main(["replay", str(bag), "--quiet", "--rate", "1000", "--no-clock"])
    out, err = capsys.readouterr()
    if rc != 0:
        assert rc == 2 and err.startswith("imcic replay: ") and "Traceback" not in err, err
        return
    published = int(out.rsplit("published ", 1)[1].split()[0])
    whole = 4 * SAMPLES + 2  # states, wrenches, references, truths and two parameter events
    assert published == whole or "recovered" in err, (published, err)


def test_a_flipped_bit_in_a_closed_bag_is_an_error_not_another_figure(
    intact: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Found by the fuzzing above: rosbags writes its MCAP chunks without CRCs, and this one bit
    # (a value of a message) changed the impact force, 22.0 N, without a word.
    bag = tmp_path / "bag"
    shutil.copytree(intact, bag)
    (mcap,) = bag.glob("*.mcap")
    raw = bytearray(mcap.read_bytes())
    raw[262129 // 8] ^= 1 << (262129 % 8)
    mcap.write_bytes(raw)
    capsys.readouterr()
    assert main(["analyze", str(bag)]) == 2
    assert "has changed since it was recorded" in capsys.readouterr().err
